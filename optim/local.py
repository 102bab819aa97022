"""Least-squares identification (Levenberg-Marquardt) and the memetic swarm-then-polish method."""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, replace

import numpy as np

from calsim.models.threads import single_blas_thread

from .budget import DEFAULT_BUDGET
from .identifiability import analyse
from .problem import Problem
from .protocols import Identifier
from .result import History, HistoryRecorder, Result, StopReason


_BASES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # problem -> its basis: analysed once per problem


def identifiable_basis(problem: Problem) -> np.ndarray:
    """(P,) bool: a basis of the identifiable parameters among the free ones (a copy; computed once per problem).

    Judged at the nominal geometry. At a perturbed point the exact dependencies of the nominal
    arm (parallel axes, target on the J6 axis) turn into directions as weak as the perturbation
    itself, which no realistic noise level lets the data resolve.
    """
    if problem not in _BASES:
        jac = problem.nominal_jacobian[:, problem.free]
        names = [n for n, f in zip(problem.names, problem.free) if f]
        report = analyse(jac, names, problem.length_mask[problem.free])
        mask = np.zeros(problem.n_params, bool)
        mask[np.flatnonzero(problem.free)[report.mask]] = True
        _BASES[problem] = mask
    return _BASES[problem].copy()


@dataclass(frozen=True)
class LevenbergMarquardt:
    """scipy's MINPACK Levenberg-Marquardt on the identifiable parameters only.

    The dependent parameters stay at their starting value (zero) and are reported as not
    identified; estimating them too would only let them drift along the null space.
    Least squares is the maximum-likelihood fit under Gaussian noise; the result is still scored
    on seed eq. (1).
    """

    xtol: float = 1e-12
    ftol: float = 1e-12
    max_nfev: int = 200
    def planned_iterations(self, budget=None, n_free=None):
        return None  # LM stops when it converges

    def minimum_budget(self, n_free=None) -> int:
        return 0

    def solve(self, problem: Problem, *, rng=None, callback=None, x0=None, method="lm", budget=None) -> Result:
        """``budget`` is ignored: LM is local and converges in a few dozen iterations (max_nfev caps it).

        The linear algebra runs on one BLAS thread (models/threads.py): no wait for a busy core.
        """
        from scipy.optimize import least_squares  # ~0.6 s to import: only when LM runs

        with single_blas_thread():
            return self._solve(problem, least_squares, callback=callback, x0=x0, method=method)

    def _solve(self, problem: Problem, least_squares, *, callback, x0, method) -> Result:
        start = time.perf_counter()
        x_full = np.zeros(problem.n_params) if x0 is None else np.array(x0, float)
        basis = identifiable_basis(problem)
        x_full[~basis] = 0.0  # not identifiable: reported as such, never left at a drifted value
        recorder = HistoryRecorder(callback)
        calls = [0]  # residual and Jacobian evaluations so far

        last = {}  # the latest residual vector, by its z: MINPACK asks the Jacobian where it has just evaluated

        def residuals(z):
            calls[0] += 1
            x = x_full.copy()
            x[basis] = z
            last["z"], last["r"] = np.array(z, float), problem.residuals(x)
            return last["r"]

        def jacobian(z):
            x = x_full.copy()
            x[basis] = z
            if "z" in last and np.array_equal(last["z"], z):
                fit = float(np.linalg.norm(last["r"].reshape(-1, 3), axis=1).sum())  # = position_errors(x).sum(), not recomputed
            else:
                fit = float(problem.position_errors(x).sum())
            calls[0] += 1
            recorder.record(fit, fit, x=x, nfev=calls[0])  # one Jacobian per LM iteration; eq. (1) of that iterate
            return problem.jacobian(x)[:, basis]

        sol = least_squares(
            residuals, x_full[basis], jac=jacobian, method="lm", xtol=self.xtol, ftol=self.ftol, max_nfev=self.max_nfev
        )
        x_final = x_full.copy()
        x_final[basis] = sol.x
        fun = float(problem.position_errors(x_final).sum())
        recorder.record(fun, fun, x=x_final, nfev=calls[0])  # the returned iterate (LM minimises squares: eq. (1) need not fall monotonically)
        status = StopReason.CONVERGED if sol.status > 0 else StopReason.MAX_EVALUATIONS
        return Result(
            method=method,
            x=x_final,
            fun=fun,
            nfev=int(sol.nfev + (sol.njev or 0)),
            nit=len(recorder.rows),
            status=status,
            history=recorder.history(),
            config={"xtol": self.xtol, "ftol": self.ftol, "max_nfev": self.max_nfev, "estimated": int(basis.sum())},
            identified=basis,
            wall_s=time.perf_counter() - start,
        )

@dataclass(frozen=True)
class Memetic:
    """A global identifier followed by a local polish started from its answer."""

    first: Identifier  # the global search
    second: LevenbergMarquardt  # the polish: its max_nfev sets the share of the budget kept for it

    def planned_iterations(self, budget, n_free):
        return self.first.planned_iterations(self._first_budget(budget), n_free)

    def minimum_budget(self, n_free) -> int:
        return self.first.minimum_budget(n_free) + 2 * self.second.max_nfev

    def _first_budget(self, budget):
        """The global stage's share: the budget less the polish's most (residuals + Jacobians, max_nfev each)."""
        return None if budget is None else budget - 2 * self.second.max_nfev

    def solve(self, problem: Problem, *, rng, callback=None, method="memetic", budget=DEFAULT_BUDGET) -> Result:
        a = self.first.solve(problem, rng=rng, callback=callback, method=method, budget=self._first_budget(budget))
        b = self.second.solve(problem, rng=rng, callback=None, x0=a.x, method=method)
        traces = (a.history.best_x, b.history.best_x)
        counts = (a.history.nfev, b.history.nfev)
        hist = History(
            np.concatenate([a.history.best, b.history.best]),
            np.concatenate([a.history.mean, b.history.mean]),
            best_x=np.concatenate(traces) if all(t is not None for t in traces) else None,
            nfev=np.concatenate([counts[0], a.nfev + counts[1]]) if all(c is not None for c in counts) else None,
        )
        return replace(
            b,
            nfev=a.nfev + b.nfev,
            nit=a.nit + b.nit,
            history=hist,
            config={"first": a.config, "second": b.config},
            wall_s=a.wall_s + b.wall_s,
        )
