"""CMA-ES as an identifier, from a maintained library: the strongest general-purpose peer of the swarms.

Two libraries sit behind one loop (``library``): "cmaes" (CyberAgent's lightweight ``cmaes``
package, the default since issue 22) and "pycma" (Hansen's ``cma`` package, the configuration
before). Neither is re-implemented here: this module asks, evaluates, tells and counts.

The search runs in the box rescaled to [-1, 1]^F (x = centre + half-width * z), so one step size
fits lengths in mm and angles in rad alike. Each generation is scored with one vectorised
``problem.fitness`` call. A run is a pure function of the numpy Generator passed in: pycma's
normal draws come from it (its ``randn`` option); ``cmaes`` draws from its own RandomState, seeded
with one integer drawn from the Generator. Neither reads nor reseeds numpy's global state.

Bounds (``bounds``): "repair" (the default) evaluates every candidate at its projection onto the
box and tells the library that fitness plus a quadratic penalty on the distance projected away
(repair-and-penalise, Hansen's "boundary handling by repair"); "library" hands the box to pycma
(its BoundTransform, one candidate at a time in Python). Why the library changed: at 40,000
evaluations the time is the library's per-generation and per-candidate Python bookkeeping, not
the fitness (docs/budgets.md, "CMA-ES", with the measured figures).
"""

from __future__ import annotations

import time
import warnings
from importlib import metadata
from dataclasses import dataclass

import numpy as np

from .budget import DEFAULT_BUDGET, Evaluations, check_budget
from .problem import Problem
from .result import HistoryRecorder, Result, StopReason


class _Pycma:
    """pycma's ask / tell / stop behind the three calls the loop needs."""

    def __init__(self, x0, sigma0, lam, rng, box: bool, max_evaluations: int):
        with warnings.catch_warnings():  # pycma warns on import when matplotlib (its plotting) is absent
            warnings.filterwarnings("ignore", message="Could not import matplotlib", category=UserWarning)
            import cma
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
        if box:
            options["bounds"] = [-1.0, 1.0]
        self.version = cma.__version__
        self.es = cma.CMAEvolutionStrategy(x0, sigma0, options)

    def ask(self) -> np.ndarray:
        return np.array(self.es.ask())

    def tell(self, z: np.ndarray, f: np.ndarray) -> None:
        self.es.tell(list(z), f.tolist())

    def stop(self) -> bool:
        return bool(self.es.stop())


class _CyberAgent:
    """CyberAgent's ``cmaes.CMA``: one candidate per ``ask``, the generation told as (x, f) pairs."""

    def __init__(self, x0, sigma0, lam, rng, box: bool, max_evaluations: int):
        import cmaes

        if box:
            raise ValueError('bounds="library" is pycma\'s BoundTransform; the cmaes library takes bounds="repair"')
        self.version = cmaes.__version__
        self.lam = lam
        self.es = cmaes.CMA(mean=x0, sigma=sigma0, population_size=lam, seed=int(rng.integers(2**32)))

    def ask(self) -> np.ndarray:
        return np.array([self.es.ask() for _ in range(self.lam)])

    def tell(self, z: np.ndarray, f: np.ndarray) -> None:
        self.es.tell(list(zip(z, f.tolist())))

    def stop(self) -> bool:
        return bool(self.es.should_stop())


class _Fcmaes:
    """fcmaes's compiled active CMA-ES (Eigen, ask / tell on the whole population in one call each).

    No bounds are handed over (the box is handled by the loop, "repair"); ``max_evaluations`` is
    the budget, which the library uses only for its step-size damping on short runs and its own
    evaluation limit (never reached first: the loop stops at the budget). The library's generator
    (PCG64, C++) is seeded with one integer drawn from the run's Generator.
    """

    def __init__(self, x0, sigma0, lam, rng, box: bool, max_evaluations: int):
        if box:
            raise ValueError('bounds="library" is pycma\'s BoundTransform; fcmaes takes bounds="repair"')
        printing = np.get_printoptions()
        from fcmaes import cmaescpp  # its modules set numpy's legacy print mode on import: undone below

        np.set_printoptions(**printing)
        self.version = metadata.version("fcmaes")
        self.es = cmaescpp.ACMA_C(len(x0), bounds=None, x0=x0, input_sigma=sigma0, popsize=lam, max_evaluations=max_evaluations, rg=rng)
        self.stopped = 0

    def ask(self) -> np.ndarray:
        return np.asarray(self.es.ask())

    def tell(self, z: np.ndarray, f: np.ndarray) -> None:
        self.stopped = self.es.tell(f)  # f belongs to the population just asked; non-zero: a stop criterion fired

    def stop(self) -> bool:
        return self.stopped != 0


LIBRARIES = {"fcmaes": _Fcmaes, "cmaes": _CyberAgent, "pycma": _Pycma}


@dataclass(frozen=True)
class CMAES:
    """CMA-ES from a library (module docstring), box repaired and penalised.

    Decisions: the start is drawn uniformly in the box from the run's generator (the swarms also
    start at random points), sigma0 = 0.5 in the rescaled box (a quarter of its width, pycma's
    advice); without a budget (the paper reading) it runs ``generations`` generations (default:
    40,000 evaluations' worth). It stops early only when the library's own termination criteria
    fire (status CONVERGED). Earlier configurations, kept for ``calsim bench``:
    ``CMAES(library="pycma", popsize=50)`` (issue 22's first step) and
    ``CMAES(library="pycma", popsize=None, bounds="library")`` (before issue 22: population
    4 + floor(3 ln F) = 13, pycma's BoundTransform).
    """

    sigma0: float = 0.5
    popsize: int | None = 50  # None: the libraries' default 4 + floor(3 ln F)
    generations: int | None = None  # budget=None: None means ceil(40,000 / population)
    bounds: str = "repair"  # "repair": projection + penalty here; "library": pycma's BoundTransform
    penalty: float = 1e3  # mm of eq. (1) per squared rescaled unit projected away ("repair")
    library: str = "fcmaes"  # a key of LIBRARIES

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
        start = time.perf_counter()
        dims = problem.n_free
        lam = self.population(dims)
        check_budget(budget, lam)
        centre = 0.5 * (problem.free_upper + problem.free_lower)
        half = 0.5 * (problem.free_upper - problem.free_lower)
        evaluate = Evaluations(lambda z: problem.fitness(centre + half * z), budget)
        repair = self.bounds == "repair"
        generations = self.planned_iterations(budget, dims)
        planned = budget if budget is not None else generations * lam
        es = LIBRARIES[self.library](rng.uniform(-1.0, 1.0, dims), self.sigma0, lam, rng, box=not repair, max_evaluations=planned)
        recorder = HistoryRecorder(callback)
        best_z, best_f = None, np.inf
        status = StopReason.MAX_ITERATIONS if budget is None else StopReason.MAX_EVALUATIONS
        for _ in range(generations):
            if es.stop():
                status = StopReason.CONVERGED
                break
            asked = es.ask()
            z = np.clip(asked, -1.0, 1.0) if repair else asked  # the point evaluated: inside the box either way
            f = evaluate(z)
            done = np.isfinite(f)
            k = int(np.argmin(f))
            if f[k] < best_f:
                best_z, best_f = z[k].copy(), float(f[k])
            recorder.record(best_f, float(np.mean(f[done])), x=problem.full(centre + half * best_z), nfev=evaluate.nfev)
            if not done.all():  # the budget ended inside this generation: nothing to tell
                break
            es.tell(asked, f + self.penalty * np.sum((asked - z) ** 2, axis=1) if repair else f)
        x = centre + half * best_z
        return Result(
            method=method,
            x=problem.full(x),
            fun=best_f,
            nfev=evaluate.nfev,
            nit=len(recorder.rows),
            status=status,
            history=recorder.history(),
            config={
                "identifier": repr(self),
                "popsize": lam,
                "sigma0": self.sigma0,
                "bounds": self.bounds,
                "budget": budget,
                "library": self.library,
                "library_version": es.version,
            },
            identified=problem.free.copy(),
            wall_s=time.perf_counter() - start,
        )
