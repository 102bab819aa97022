"""The seed's future-work comparators: DE and SA from scipy, GA and GWO written here.

All are scored on seed eq. (1) over the free parameters inside the problem's bounds. Each takes
``budget`` fitness evaluations (optim/budget.py: the generation count follows from it, the last
generation may be partial); ``budget=None`` runs the configured generations instead.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .budget import DEFAULT_BUDGET, Evaluations, check_budget, finite_mean, planned_iterations
from .problem import Problem
from .result import HistoryRecorder, Result, StopReason


def _status(budget) -> StopReason:
    return StopReason.MAX_ITERATIONS if budget is None else StopReason.MAX_EVALUATIONS


def _result(method, problem, x, fun, nfev, nit, status, recorder, config, start):
    return Result(
        method=method,
        x=problem.full(x),
        fun=float(fun),
        nfev=int(nfev),
        nit=int(nit),
        status=status,
        history=recorder.history(),
        config=config,
        identified=problem.free.copy(),
        wall_s=time.perf_counter() - start,
    )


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

    def solve(self, problem: Problem, *, rng, callback=None, method="de", budget: int | None = DEFAULT_BUDGET) -> Result:
        start = time.perf_counter()
        recorder = HistoryRecorder(callback)
        check_budget(budget, self.popsize * problem.n_free)
        evaluate = Evaluations(problem.fitness, budget)  # a trial past the budget scores +inf: never accepted

        def func(xt):  # vectorized: (F, S) -> (S,)
            return evaluate(np.ascontiguousarray(xt.T))

        def on_iter(intermediate_result):
            pop_f = intermediate_result.population_energies
            recorder.record(float(intermediate_result.fun), float(np.mean(pop_f)), x=problem.full(intermediate_result.x), nfev=evaluate.nfev)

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
        return _result(method, problem, sol.x, sol.fun, evaluate.nfev, sol.nit, _status(budget), recorder, _cfg(self, budget), start)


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

    def solve(self, problem: Problem, *, rng, callback=None, method="sa", budget: int | None = DEFAULT_BUDGET) -> Result:
        start = time.perf_counter()
        recorder = HistoryRecorder(callback)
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
                recorder.record(best[0], f, nfev=count[0])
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
        recorder.record(min(best[0], sol.fun), float(sol.fun), nfev=count[0])
        # nit counts history rows (blocks of 200 evaluations), not scipy's annealing cycles
        status = StopReason.MAX_EVALUATIONS if count[0] >= limit else StopReason.MAX_ITERATIONS  # the budget met, or said it was not
        return _result(method, problem, sol.x, sol.fun, count[0], len(recorder.rows), status, recorder, _cfg(self, budget), start)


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

    def solve(self, problem: Problem, *, rng, callback=None, method="ga", budget: int | None = DEFAULT_BUDGET) -> Result:
        start = time.perf_counter()
        lower, upper = problem.free_lower, problem.free_upper
        span = upper - lower
        n, dims = self.population, problem.n_free
        check_budget(budget, n)
        evaluate = Evaluations(problem.fitness, budget)
        generations = self.planned_iterations(budget, dims)
        x = rng.uniform(lower, upper, (n, dims))
        f = evaluate(x)
        recorder = HistoryRecorder(callback)
        for _ in range(generations):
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
            recorder.record(float(f.min()), finite_mean(f), x=problem.full(x[int(np.argmin(f))]), nfev=evaluate.nfev)
        k = int(np.argmin(f))
        return _result(method, problem, x[k], f[k], evaluate.nfev, generations, _status(budget), recorder, _cfg(self, budget), start)


@dataclass(frozen=True)
class GreyWolf:
    """Grey wolf optimiser (Mirjalili et al. 2014): a falls linearly 2 -> 0, wolves follow alpha, beta, delta."""

    wolves: int = 200
    iterations: int = 200

    def minimum_budget(self, n_free: int) -> int:
        return self.wolves

    def planned_iterations(self, budget: int | None, n_free: int) -> int:
        return planned_iterations(budget, self.wolves, self.wolves, self.iterations)

    def solve(self, problem: Problem, *, rng, callback=None, method="gwo", budget: int | None = DEFAULT_BUDGET) -> Result:
        start = time.perf_counter()
        lower, upper = problem.free_lower, problem.free_upper
        n, dims = self.wolves, problem.n_free
        check_budget(budget, n)
        evaluate = Evaluations(problem.fitness, budget)
        iterations = self.planned_iterations(budget, dims)
        x = rng.uniform(lower, upper, (n, dims))
        f = evaluate(x)
        order = np.argsort(f, kind="stable")[:3]
        leaders, leaders_f = x[order].copy(), f[order].copy()
        recorder = HistoryRecorder(callback)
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
            recorder.record(float(leaders_f[0]), finite_mean(f), x=problem.full(leaders[0]), nfev=evaluate.nfev)
        return _result(method, problem, leaders[0], leaders_f[0], evaluate.nfev, iterations, _status(budget), recorder, _cfg(self, budget), start)


def _cfg(identifier, budget) -> dict:
    return {"identifier": repr(identifier), **identifier.__dict__, "budget": budget}
