"""CMA-ES (Hansen's ``cma`` package) as an identifier: the strongest general-purpose peer of the swarms.

The search runs in the box rescaled to [-1, 1]^F (x = centre + half-width * z), so one step size
fits lengths in mm and angles in rad alike. Each generation is scored with one vectorised
``problem.fitness`` call (ask / tell). The library's normal draws come from the numpy Generator
passed in (its ``randn`` option), so a run is a pure function of that generator: it neither
reads nor reseeds numpy's global state.

Bounds (``bounds``): "repair" (the default) evaluates every candidate at its projection onto the
box and tells the library that fitness plus a quadratic penalty on the distance projected away
(repair-and-penalise, Hansen's "boundary handling by repair"); "library" hands the box to pycma
(its BoundTransform, which repairs one candidate at a time in Python: about half of the wall time
at population 13). With the population raised from the library's 13 to 50 the run makes 800
generations instead of 3,077 at 40,000 evaluations, and pycma's per-generation bookkeeping, not
the fitness, was the cost (docs/budgets.md, "CMA-ES").
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np

from .budget import DEFAULT_BUDGET, Evaluations, check_budget
from .problem import Problem
from .result import HistoryRecorder, Result, StopReason


@dataclass(frozen=True)
class CMAES:
    """pycma's CMA-ES, population 50, box repaired and penalised (module docstring).

    Decisions: the start is drawn uniformly in the box from the run's generator (the swarms also
    start at random points), sigma0 = 0.5 in the rescaled box (a quarter of its width, pycma's
    advice); without a budget (the paper reading) it runs ``generations`` generations (default:
    40,000 evaluations' worth). It stops early only when the library's own termination criteria
    fire (status CONVERGED). ``CMAES(popsize=None, bounds="library")`` is the configuration before
    issue 22 (population 4 + floor(3 ln F) = 13, pycma's BoundTransform), kept for ``calsim bench``.
    """

    sigma0: float = 0.5
    popsize: int | None = 50  # None: the library's default 4 + floor(3 ln F)
    generations: int | None = None  # budget=None: None means ceil(40,000 / population)
    bounds: str = "repair"  # "repair": projection + penalty here; "library": pycma's BoundTransform
    penalty: float = 1e3  # mm of eq. (1) per squared rescaled unit projected away ("repair")

    def population(self, n_free: int) -> int:
        return self.popsize or 4 + int(3 * np.log(n_free))

    def minimum_budget(self, n_free: int) -> int:
        return self.population(n_free)

    def planned_iterations(self, budget: int | None, n_free: int) -> int | None:
        lam = self.population(n_free)
        if budget is None:
            return self.generations if self.generations is not None else -(-DEFAULT_BUDGET // lam)
        return -(-budget // lam)

    def solve(self, problem: Problem, *, rng, callback=None, method="cmaes", budget: int | None = DEFAULT_BUDGET) -> Result:
        with warnings.catch_warnings():  # pycma warns on import when matplotlib (its plotting) is absent
            warnings.filterwarnings("ignore", message="Could not import matplotlib", category=UserWarning)
            import cma

        start = time.perf_counter()
        dims = problem.n_free
        lam = self.population(dims)
        check_budget(budget, lam)
        centre = 0.5 * (problem.free_upper + problem.free_lower)
        half = 0.5 * (problem.free_upper - problem.free_lower)
        evaluate = Evaluations(lambda z: problem.fitness(centre + half * z), budget)
        repair = self.bounds == "repair"
        options = {
            "popsize": lam,
            "randn": lambda *shape: rng.standard_normal(shape),
            "seed": np.nan,  # no seeding of numpy's global generator: the draws come from rng
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "maxfevals": np.inf,  # the budget is counted here, partial last generation included
            "maxiter": np.inf,
        }
        if not repair:
            options["bounds"] = [-1.0, 1.0]
        es = cma.CMAEvolutionStrategy(rng.uniform(-1.0, 1.0, dims), self.sigma0, options)
        recorder = HistoryRecorder(callback)
        best_z, best_f = None, np.inf
        generations = self.planned_iterations(budget, dims)
        status = StopReason.MAX_ITERATIONS if budget is None else StopReason.MAX_EVALUATIONS
        for _ in range(generations):
            if es.stop():
                status = StopReason.CONVERGED
                break
            asked = np.array(es.ask())
            z = np.clip(asked, -1.0, 1.0) if repair else asked  # the point evaluated: inside the box either way
            f = evaluate(z)
            done = np.isfinite(f)
            k = int(np.argmin(f))
            if f[k] < best_f:
                best_z, best_f = z[k].copy(), float(f[k])
            recorder.record(best_f, float(np.mean(f[done])), x=problem.full(centre + half * best_z), nfev=evaluate.nfev)
            if not done.all():  # the budget ended inside this generation: nothing to tell
                break
            told = f + self.penalty * np.sum((asked - z) ** 2, axis=1) if repair else f
            es.tell(list(asked), told.tolist())
        x = centre + half * best_z
        return Result(
            method=method,
            x=problem.full(x),
            fun=best_f,
            nfev=evaluate.nfev,
            nit=len(recorder.rows),
            status=status,
            history=recorder.history(),
            config={"identifier": repr(self), "popsize": lam, "sigma0": self.sigma0, "bounds": self.bounds, "budget": budget, "cma_version": cma.__version__},
            identified=problem.free.copy(),
            wall_s=time.perf_counter() - start,
        )
