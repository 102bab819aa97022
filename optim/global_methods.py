"""The seed's future-work comparators: DE and SA from scipy, GA and GWO written here.

All are scored on seed eq. (1) over the free parameters inside the problem's bounds. Each takes
``budget`` fitness evaluations (optim/budget.py: the generation count follows from it, the last
generation may be partial); ``budget=None`` runs the configured generations instead. GA and GWO
are population methods of the driver (optim/driver.py: their ``steps`` is their start and their
step); DE and SA run scipy's own loop inside the driver's ``Run`` (budget, timer, history, Result).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .budget import DEFAULT_BUDGET, Evaluations, finite_mean, planned_iterations
from .driver import Row, Run, Steps, drive
from .problem import Problem
from .protocols import Callback
from .result import Result, StopReason


@dataclass(frozen=True)
class DifferentialEvolution:
    """scipy.optimize.differential_evolution, vectorised; population = popsize x dims."""

    popsize: int = 9  # x 24 dims = 216 members, close to the swarms' 200
    maxiter: int = 200
    mutation: tuple = (0.5, 1.0)
    recombination: float = 0.7
    strategy: str = "best1bin"

    def minimum_budget(self, n_free: int) -> int:
        return self.popsize * n_free

    def planned_iterations(self, budget: int | None, n_free: int) -> int:
        members = self.popsize * n_free
        return planned_iterations(budget, members, members, self.maxiter)

    def solve(
        self, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, method: str = "de", budget: int | None = DEFAULT_BUDGET
    ) -> Result:
        run = Run(problem, method=method, callback=callback, budget=budget, initial=self.minimum_budget(problem.n_free))
        evaluate = run.evaluate  # a trial past the budget scores +inf: never accepted

        def func(xt):  # vectorized: (F, S) -> (S,)
            return evaluate(np.ascontiguousarray(xt.T))

        def on_iter(intermediate_result):
            pop_f = intermediate_result.population_energies
            run.record(Row(float(intermediate_result.fun), float(np.mean(pop_f)), intermediate_result.x))

        from scipy.optimize import differential_evolution  # ~0.6 s to import: only when this method runs

        sol = differential_evolution(
            func,
            list(zip(problem.free_lower, problem.free_upper)),
            strategy=self.strategy,
            maxiter=self.planned_iterations(budget, problem.n_free),
            popsize=self.popsize,
            mutation=self.mutation,
            recombination=self.recombination,
            tol=0.0,
            atol=0.0,
            polish=False,
            vectorized=True,
            updating="deferred",
            rng=rng,
            callback=on_iter,
        )
        return run.result(sol.x, sol.fun, nit=sol.nit, config=_cfg(self, budget))


@dataclass(frozen=True)
class SimulatedAnnealing:
    """scipy.optimize.dual_annealing without its local search: plain generalised SA."""

    maxfun: int = 40_000
    initial_temp: float = 5230.0
    visit: float = 2.62

    def minimum_budget(self, n_free: int) -> int:
        return 1

    def planned_iterations(self, budget: int | None, n_free: int) -> int:
        return (self.maxfun if budget is None else budget) // 200  # one history row per 200 evaluations

    def solve(
        self, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, method: str = "sa", budget: int | None = DEFAULT_BUDGET
    ) -> Result:
        run = Run(problem, method=method, callback=callback, budget=budget, initial=self.minimum_budget(problem.n_free))
        best = [np.inf]
        count = [0]
        limit = self.maxfun if budget is None else budget

        def func(x):
            if count[0] >= limit:  # past the budget: not evaluated, never accepted
                return np.inf
            f = float(problem.fitness(x))
            count[0] += 1
            best[0] = min(best[0], f)
            if count[0] % 200 == 0:  # one history row per 200 evaluations, like a swarm iteration
                run.record(Row(best[0], f), nfev=count[0])
            return f

        from scipy.optimize import dual_annealing

        sol = dual_annealing(
            func,
            list(zip(problem.free_lower, problem.free_upper)),
            maxfun=limit,
            # scipy's default maxiter=1000 stopped near 48,000 evaluations whatever the budget (issue 17,
            # defect 9); an annealing iteration costs at least one evaluation, so maxfun binds first.
            # The temperature schedule does not depend on maxiter: budgets below 48,000 run as before.
            maxiter=limit,
            initial_temp=self.initial_temp,
            visit=self.visit,
            no_local_search=True,
            rng=rng,
        )
        run.record(Row(min(best[0], sol.fun), float(sol.fun)), nfev=count[0])
        # nit counts history rows (blocks of 200 evaluations), not scipy's annealing cycles
        status = StopReason.MAX_EVALUATIONS if count[0] >= limit else StopReason.MAX_ITERATIONS  # the budget met, or said it was not
        return run.result(sol.x, sol.fun, nit=run.iterations, config=_cfg(self, budget), status=status, nfev=count[0])


@dataclass(frozen=True)
class GeneticAlgorithm:
    """Real-coded GA: tournament selection, BLX-alpha crossover, Gaussian mutation, elitism."""

    population: int = 200
    generations: int = 200
    tournament: int = 3
    blx_alpha: float = 0.3
    mutation_rate: float = 0.1  # per gene
    mutation_sigma: float = 0.05  # fraction of the bounds range
    elite: int = 2

    def minimum_budget(self, n_free: int) -> int:
        return self.population

    def planned_iterations(self, budget: int | None, n_free: int) -> int:
        return planned_iterations(budget, self.population, self.population - self.elite, self.generations)

    def run_config(self, budget: int | None, iterations: int) -> dict:
        return _cfg(self, budget)

    def solve(
        self, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, method: str = "ga", budget: int | None = DEFAULT_BUDGET
    ) -> Result:
        return drive(self, problem, rng=rng, callback=callback, name=method, budget=budget)

    def steps(self, problem: Problem, evaluate: Evaluations, rng: np.random.Generator, iterations: int) -> Steps:
        lower, upper = problem.free_lower, problem.free_upper
        span = upper - lower
        n, dims = self.population, problem.n_free
        x = rng.uniform(lower, upper, (n, dims))
        f = evaluate(x)
        for _ in range(iterations):
            order = np.argsort(f, kind="stable")
            elite_x, elite_f = x[order[: self.elite]], f[order[: self.elite]]
            n_child = n - self.elite
            contenders = rng.integers(0, n, (2, n_child, self.tournament))
            parents = np.take_along_axis(contenders, np.argmin(f[contenders], axis=2)[..., None], axis=2)[..., 0]
            p1, p2 = x[parents[0]], x[parents[1]]
            lo, hi = np.minimum(p1, p2), np.maximum(p1, p2)
            reach = self.blx_alpha * (hi - lo)
            child = rng.uniform(lo - reach, hi + reach)
            mutate = rng.random(child.shape) < self.mutation_rate
            child = child + mutate * rng.standard_normal(child.shape) * self.mutation_sigma * span
            child = np.clip(child, lower, upper)
            child_f = evaluate(child)
            x, f = np.concatenate([elite_x, child]), np.concatenate([elite_f, child_f])
            yield Row(float(f.min()), finite_mean(f), x[int(np.argmin(f))])
        k = int(np.argmin(f))
        return x[k], f[k]


@dataclass(frozen=True)
class GreyWolf:
    """Grey wolf optimiser (Mirjalili et al. 2014): a falls linearly 2 -> 0, wolves follow alpha, beta, delta."""

    wolves: int = 200
    iterations: int = 200

    def minimum_budget(self, n_free: int) -> int:
        return self.wolves

    def planned_iterations(self, budget: int | None, n_free: int) -> int:
        return planned_iterations(budget, self.wolves, self.wolves, self.iterations)

    def run_config(self, budget: int | None, iterations: int) -> dict:
        return _cfg(self, budget)

    def solve(
        self, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, method: str = "gwo", budget: int | None = DEFAULT_BUDGET
    ) -> Result:
        return drive(self, problem, rng=rng, callback=callback, name=method, budget=budget)

    def steps(self, problem: Problem, evaluate: Evaluations, rng: np.random.Generator, iterations: int) -> Steps:
        lower, upper = problem.free_lower, problem.free_upper
        n, dims = self.wolves, problem.n_free
        x = rng.uniform(lower, upper, (n, dims))
        f = evaluate(x)
        order = np.argsort(f, kind="stable")[:3]
        leaders, leaders_f = x[order].copy(), f[order].copy()
        for t in range(iterations):
            a = 2.0 * (1.0 - t / max(iterations - 1, 1))
            moved = np.zeros_like(x)
            for leader in leaders:
                big_a = a * (2.0 * rng.random((n, dims)) - 1.0)
                big_c = 2.0 * rng.random((n, dims))
                moved += leader - big_a * np.abs(big_c * leader - x)
            x = np.clip(moved / 3.0, lower, upper)
            f = evaluate(x)
            pool_x, pool_f = np.concatenate([leaders, x]), np.concatenate([leaders_f, f])
            order = np.argsort(pool_f, kind="stable")[:3]
            leaders, leaders_f = pool_x[order].copy(), pool_f[order].copy()
            yield Row(float(leaders_f[0]), finite_mean(f), leaders[0])
        return leaders[0], leaders_f[0]


def _cfg(identifier, budget) -> dict:
    return {"identifier": repr(identifier), **identifier.__dict__, "budget": budget}
