"""The ridge fit towards the nominal model, and the basis and scales it works in (optim/model_selection.py has the theory).

``ridge_basis`` picks the identifiable parameters, frame blocks first and never penalised;
``basis_scale`` gives each one's RMS displacement per unit (the ridge's units);
``RidgeLeastSquares`` is Levenberg-Marquardt on the residuals augmented by sqrt(lambda n_rows) s x.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .identifiability import analyse
from .local import LevenbergMarquardt, identifiable_basis
from .problem import Problem
from .result import HistoryRecorder, Result, StopReason

RANK_RTOL = 1e-10  # singular values below this fraction of the largest count as zero in an unregularised solve


def ridge_basis(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """(P,) bool basis and (P,) bool penalised: the identifiable parameters, frame blocks first.

    Without frame blocks this is ``identifiable_basis``, every basis entry penalised. With
    ``--estimate base,tool`` the registration is what the data fix first: the blocks' own
    identifiable columns join the basis unpenalised (a ridge towards a prior registration would
    pull the arm towards an arbitrary frame), and a model parameter joins it only for what the
    blocks cannot explain (its column with the blocks' span projected out), so that a joint offset
    that merely repeats the base (the torso's dd1 against base z) is not kept, penalised, in place
    of the base parameter that carries it.
    """
    n_model = problem.model.n_params
    if problem.n_params == n_model:
        basis = identifiable_basis(problem)
        return basis, basis.copy()
    jac = problem.jacobian(np.zeros(problem.n_params)).reshape(-1, problem.n_params)
    free = np.asarray(problem.free, bool)
    block = free & (np.arange(problem.n_params) >= n_model)
    model = free & ~block
    lengths = np.asarray(problem.length_mask, bool)
    names = list(problem.names)
    basis = np.zeros(problem.n_params, bool)
    cols = np.flatnonzero(block)
    report = analyse(jac[:, cols], [names[i] for i in cols], lengths[cols])
    basis[cols[report.mask]] = True
    q, sv, _ = np.linalg.svd(jac[:, basis], full_matrices=False)
    q = q[:, sv > RANK_RTOL * (sv[0] if sv.size else 1.0)]
    cols = np.flatnonzero(model)
    rest = jac[:, cols] - q @ (q.T @ jac[:, cols])  # what the frame blocks cannot explain
    report = analyse(rest, [names[i] for i in cols], lengths[cols])
    basis[cols[report.mask]] = True
    return basis, basis & model


def basis_scale(problem: Problem, basis: np.ndarray) -> np.ndarray:
    """(L,) s_j = |J_j| / sqrt(n_rows) at the nominal geometry (the ridge's units)."""
    jac = problem.jacobian(np.zeros(problem.n_params))[:, basis]
    s = np.linalg.norm(jac, axis=0) / math.sqrt(jac.shape[0])
    return np.where(s > 0, s, 1.0)


@dataclass(frozen=True)
class RidgeLeastSquares:
    """Levenberg-Marquardt on the identifiable basis with a ridge towards nominal (module docstring)."""

    ridge: float
    local: LevenbergMarquardt = LevenbergMarquardt()

    def planned_iterations(self, budget=None, n_free=None):
        return None

    def minimum_budget(self, n_free=None) -> int:
        return 0

    def solve(self, problem: Problem, *, rng=None, callback=None, x0=None, method="lm", budget=None) -> Result:
        from scipy.optimize import least_squares  # only when it runs

        start = time.perf_counter()
        basis, penalised = ridge_basis(problem)
        scale = basis_scale(problem, basis)
        weight = (math.sqrt(self.ridge * 3 * problem.n_poses) * scale)[penalised[basis]]  # frame blocks: no ridge
        pen = penalised[basis]
        recorder = HistoryRecorder(callback)
        x_full = np.zeros(problem.n_params)

        def full(z):
            x = x_full.copy()
            x[basis] = z
            return x

        def residuals(z):
            return np.concatenate([problem.residuals(full(z)), weight * z[pen]])

        def jacobian(z):
            x = full(z)
            fit = float(problem.position_errors(x).sum())
            recorder.record(fit, fit, x=x, nfev=len(recorder.rows) + 1)
            return np.vstack([problem.jacobian(x)[:, basis], np.diag(weight) @ np.eye(len(pen))[pen]])

        sol = least_squares(residuals, np.zeros(int(basis.sum())), jac=jacobian, method="lm", xtol=self.local.xtol, ftol=self.local.ftol, max_nfev=self.local.max_nfev)
        x = full(sol.x)
        fun = float(problem.position_errors(x).sum())
        recorder.record(fun, fun, x=x, nfev=len(recorder.rows) + 1)
        return Result(
            method=method, x=x, fun=fun, nfev=int(sol.nfev + (sol.njev or 0)), nit=len(recorder.rows),
            status=StopReason.CONVERGED if sol.status > 0 else StopReason.MAX_EVALUATIONS, history=recorder.history(),
            config={"xtol": self.local.xtol, "ftol": self.local.ftol, "max_nfev": self.local.max_nfev, "estimated": int(basis.sum()),
                    "ridge": self.ridge, "ridge_units": "lambda: |r|^2 + lambda n_rows |s x|^2 (optim/model_selection.py)"},
            identified=basis, wall_s=time.perf_counter() - start,
        )
