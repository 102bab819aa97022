"""Model selection and regularisation by cross-validation on the identification data alone.

``select(robot, dataset)`` ranks identification models (every registered geometric model that
applies to the robot and, where the robot file has masses, its ``+compliance`` variant) by their
cross-validated held-out RMS position error, each at the ridge strength that cross-validates
best, and names the winner: the simplest model (fewest identifiable parameters) whose score is
within one standard error of the lowest score (the standard error over the poses,
``rms_standard_error``). A richer model wins only when it beats the simpler ones by more than
the noise of the score itself; on small campaigns the lowest score alone over-fits
(docs/models.md, "Choosing a model"). Nothing from a validation file is used: the folds split
the identification poses (docs/identification.md, "Model selection").

Ridge towards the nominal model, in scaled parameter units. With the basis columns J_j of the
Jacobian (the identifiable parameters, optim/local.py) and s_j = |J_j| / sqrt(n_rows) (the RMS
displacement, mm, a unit of parameter j causes), z_j = s_j x_j and the regularised fit is

    min_x  |r(x)|^2 + lambda * n_rows * |z|^2,

i.e. mean squared residual (mm^2) + lambda x mean squared parameter displacement (mm^2): lambda is
dimensionless and does not change with N. lambda = 0 is plain least squares. The effective
degrees of freedom are sum_i s_i^2 / (s_i^2 + lambda n_rows) over the singular values s_i of
J diag(1/s) (L for lambda = 0).

Cross-validation. The model is fitted once on all identification poses (Levenberg-Marquardt,
x_hat) and linearised there: every fold's fit is one regularised linear least-squares solve
(SVD of the training rows, all lambdas at once), and its held-out residual is the linearised one.
Because the model is linear in x to within its curvature over the small step x_fold - x_hat, this
is the fold's own fit to first order; x_hat carries information from the held-out fold only
through the curvature (second order). Folds: k-fold (default 5) over the poses in a seeded random
order, or leave-one-out (k = N); several targets of one pose stay in one fold.

The ridge fit itself (``RidgeLeastSquares``, optim/ridge.py) is scipy's Levenberg-Marquardt on
the residuals augmented by sqrt(lambda n_rows) z, with the scales s fixed at the nominal geometry.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import Robot
from calsim.models.threads import single_blas_thread

from .identifiability import COMPRESS_ROWS
from .idmodels import COMPLIANCE, GRAVITY, HARMONICS, MODELS, get_model
from .coverage import is_data_driven, left_out_reason
from .misfit import NoiseStatement, misfit_test
from .problem import Problem
from .ridge import RANK_RTOL, RidgeLeastSquares, basis_scale, ridge_basis  # noqa: F401  (part of this module's interface)

RIDGE_GRID = (0.0, *(float(v) for v in 10.0 ** np.arange(-9.0, 0.25, 0.5)))  # lambda candidates of --ridge auto
DEFAULT_FOLDS = 5
RULE = ("the simplest model (fewest identifiable parameters) whose cross-validated RMS position error on the identification "
        "poses (linearised fold fits) is within one standard error of the lowest")


def parse_ridge(text) -> float | str | None:
    """``--ridge``: 'auto' (chosen by cross-validation), 'none' / None (no ridge: None), or a number >= 0."""
    if text is None:
        return None
    if isinstance(text, str):
        word = text.strip().lower()
        if word == "auto":
            return "auto"
        if word == "none":
            return None
        try:
            text = float(word)
        except ValueError:
            raise InputError(f"--ridge must be auto, none or a number >= 0, got {text!r}") from None
    if not (math.isfinite(text) and text >= 0):
        raise InputError(f"--ridge must be auto, none or a finite number >= 0, got {text!r}")
    return float(text)


def parse_folds(text) -> int | None:
    """``--cv``: a fold count k >= 2, or 'loo' (leave-one-out: None)."""
    if isinstance(text, str) and text.strip().lower() == "loo":
        return None
    try:
        k = int(text)
    except (TypeError, ValueError):
        raise InputError(f"--cv must be a number of folds (>= 2) or loo, got {text!r}") from None
    if k < 2:
        raise InputError(f"--cv must be at least 2 folds (or loo), got {text!r}")
    return k


def candidate_names(robot: Robot) -> list[str]:
    """Registered models that apply to ``robot``, simplest first, each followed by +compliance (when the robot has masses), +gravity,
    +harmonics and +gravity+harmonics (revolute joints)."""
    names = []
    for name, entry in MODELS.items():
        try:
            entry.build(robot)
        except InputError:
            continue  # e.g. dh-hayati on an arm without parallel axes
        names.append(name)
        if robot.has_masses:
            names.append(f"{name}+{COMPLIANCE}")
        names.append(f"{name}+{GRAVITY}")
        if not all(robot.prismatic):  # joint transmission errors, alone and with the sag (optim/idmodels/harmonics.py)
            names += [f"{name}+{HARMONICS}", f"{name}+{GRAVITY}+{HARMONICS}"]
    return names


def fold_of_poses(n_poses: int, folds: int | None, seed: int = 0) -> np.ndarray:
    """(n_poses,) fold index of each pose: a seeded random order dealt round-robin; folds None: one pose each."""
    if folds is None:
        return np.arange(n_poses)
    order = np.random.default_rng(np.random.SeedSequence([seed, 0x43564B46])).permutation(n_poses)
    out = np.empty(n_poses, int)
    out[order] = np.arange(n_poses) % folds
    return out


@dataclass(frozen=True)
class Linearised:
    """A model's fit on all poses, linearised for the fold solves: rows r (3n,), scaled basis Jacobian A (3n, L)."""

    residual: np.ndarray  # (3n,) r(x_hat), mm
    scaled: np.ndarray  # (3n, L) J_B diag(1/s) at x_hat
    z_hat: np.ndarray  # (L,) s * x_hat on the basis
    scale: np.ndarray  # (L,) s_j, mm per unit of parameter j (RMS over the rows)
    penalised: np.ndarray | None = None  # (L,) bool, False for frame-block columns (no ridge); None: all


def linearise(problem: Problem, x_hat: np.ndarray, basis: np.ndarray, scale: np.ndarray, penalised: np.ndarray | None = None) -> Linearised:
    jac = problem.jacobian(x_hat)[:, basis]
    pen = None if penalised is None or penalised[basis].all() else np.asarray(penalised, bool)[basis]
    return Linearised(problem.residuals(x_hat), jac / scale, scale * x_hat[basis], scale, pen)


def _solve(a: np.ndarray, b: np.ndarray, mus: np.ndarray, penalised: np.ndarray | None = None) -> np.ndarray:
    """(R, L) w minimising |b + a w|^2 + mu |w_pen|^2 for each mu (R,); mu 0: the pseudo-inverse solution.

    ``penalised`` (L,) bool: the columns the ridge acts on (None: all). The others (frame blocks)
    are eliminated exactly: with F their columns and P the projector off span(F), the penalised
    part solves |P b + P A_pen w|^2 + mu |w|^2 and the free part is the least-squares rest.
    """
    if a.shape[0] > COMPRESS_ROWS and a.shape[0] > a.shape[1] + 1:
        a, b = _packed(a, b)  # same solution from (L+1) rows: every quantity below is an inner product of [a b]'s columns
    if penalised is not None and not penalised.all():
        free = a[:, ~penalised]
        q, sv, _ = np.linalg.svd(free, full_matrices=False)
        q = q[:, sv > RANK_RTOL * (sv[0] if sv.size else 1.0)]
        a_pen = a[:, penalised]
        w_pen = _solve(a_pen - q @ (q.T @ a_pen), b - q @ (q.T @ b), mus)  # (R, L_pen)
        rest = b[None, :] + w_pen @ a_pen.T  # (R, rows)
        w_free = -np.linalg.lstsq(free, rest.T, rcond=None)[0].T  # (R, L_free)
        w = np.empty((len(mus), a.shape[1]))
        w[:, penalised], w[:, ~penalised] = w_pen, w_free
        return w
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    ub = u.T @ b
    keep = s > RANK_RTOL * (s[0] if s.size else 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(mus[:, None] > 0, s / (s**2 + mus[:, None]), np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0))
    return -(gain * ub) @ vt


def _packed(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_a, r_b) with [a b] = Q [R_a r_b], (L+1) rows: ``_solve`` needs only inner products of those
    columns, which Q keeps (the same w up to rounding; docs/budgets.md, "Scale"). Folds of up to
    COMPRESS_ROWS rows keep the direct path, bit for bit."""
    r = np.linalg.qr(np.hstack([a, b[:, None]]), mode="r")
    return r[:, :-1], r[:, -1]


def cross_validate(lin: Linearised, pose_rows: np.ndarray, fold: np.ndarray, ridges) -> tuple[np.ndarray, np.ndarray]:
    """(R,) CV RMS position error, mm, and (R,) flags 'every training fold is overdetermined', per lambda.

    pose_rows: (n,) pose index of each measured point (row of 3 coordinates); fold: (n_poses,).
    """
    squared, determined = pose_squared_errors(lin, pose_rows, fold, ridges)
    return np.sqrt(squared.sum(axis=1) / len(pose_rows)), determined  # RMS over measured points (pose x target), as error_stats' rms_mm


def pose_squared_errors(lin: Linearised, pose_rows: np.ndarray, fold: np.ndarray, ridges) -> tuple[np.ndarray, np.ndarray]:
    """(R, n_poses) held-out squared position error of each pose (its rows summed), mm^2, and (R,) the flags of ``cross_validate``."""
    ridges = np.asarray(ridges, float)
    n_poses = len(fold)
    row_pose = np.repeat(pose_rows, 3)
    row_fold = fold[row_pose]
    b_all = lin.residual - lin.scaled @ lin.z_hat  # r + A (w - z_hat) = b + A w
    squared = np.zeros((len(ridges), n_poses))
    determined = np.ones(len(ridges), bool)
    for f in np.unique(fold):
        test = row_fold == f
        train = ~test
        n_train = int(train.sum())
        w = _solve(lin.scaled[train], b_all[train], ridges * n_train, lin.penalised)  # (R, L)
        if n_train <= lin.scaled.shape[1]:
            determined &= ridges > 0
        err = b_all[test][None, :] + w @ lin.scaled[test].T  # (R, rows)
        for r in range(len(ridges)):
            squared[r] += np.bincount(row_pose[test], weights=err[r] ** 2, minlength=n_poses)
    return squared, determined


def rms_standard_error(pose_squared: np.ndarray, n_points: int) -> float:
    """Standard error, mm, of the CV RMS sqrt(sum(pose_squared) / n_points) over the poses (n_poses,).

    The poses are the independent units (a pose's targets share its fold): the mean squared error
    has standard error std(e) / sqrt(P) over the per-pose terms e = P pose_squared / n_points, and
    the RMS, its square root, sd(MSE) / (2 RMS) to first order.
    """
    n_poses = len(pose_squared)
    if n_poses < 2:
        return math.inf
    per_pose = pose_squared * n_poses / n_points
    mse = float(per_pose.mean())
    if mse <= 0:
        return 0.0
    return float(per_pose.std(ddof=1) / math.sqrt(n_poses) / (2.0 * math.sqrt(mse)))


def effective_dof(lin: Linearised, ridge: float) -> float:
    """sum s_i^2 / (s_i^2 + lambda n_rows) of the scaled Jacobian: L at lambda 0, falling as lambda grows."""
    a, fixed = lin.scaled, 0.0
    if lin.penalised is not None:  # frame blocks count whole; the ridge acts on what they leave
        free = a[:, ~lin.penalised]
        q, sv, _ = np.linalg.svd(free, full_matrices=False)
        q = q[:, sv > RANK_RTOL * (sv[0] if sv.size else 1.0)]
        a, fixed = a[:, lin.penalised] - q @ (q.T @ a[:, lin.penalised]), float(q.shape[1])
    s = np.linalg.svd(a, compute_uv=False)
    if ridge == 0:
        return fixed + (float(np.sum(s > RANK_RTOL * s[0])) if s.size else 0.0)
    return fixed + float(np.sum(s**2 / (s**2 + ridge * a.shape[0])))


@dataclass(frozen=True)
class Row:
    model: str
    n_params: int
    identifiable: int  # L, the rank
    ridge: float | None  # lambda chosen (None: the model could not be cross-validated)
    edof: float | None
    cv_rms_mm: float | None
    fit_rms_mm: float
    sigma_ratio: float | None
    p_value: float | None
    note: str = ""
    cv_se_mm: float | None = None  # standard error of cv_rms_mm over the poses (rms_standard_error)

    def to_dict(self) -> dict:
        return {
            "model": self.model, "n_params": self.n_params, "identifiable": self.identifiable, "ridge": self.ridge,
            "edof": self.edof, "cv_rms_mm": self.cv_rms_mm, "cv_se_mm": self.cv_se_mm, "fit_rms_mm": self.fit_rms_mm,
            "misfit_sigma_ratio": self.sigma_ratio, "misfit_p_value": self.p_value, "note": self.note,
        }


@dataclass(frozen=True)
class Selection:
    rows: tuple[Row, ...]
    winner: str
    ridge: float
    folds: int | None  # None: leave-one-out
    ridge_mode: str  # "auto" (chosen per model), "fixed"
    wall_s: float = 0.0
    lowest: str | None = None  # the model of the lowest CV score (the winner, or a richer one within one standard error of it)
    left_out: str | None = None  # why the data-driven joint terms were not candidates (optim/coverage.py), None: they were

    def to_dict(self) -> dict:
        return {
            "criterion": RULE,
            "lowest_cv": self.lowest or self.winner,
            "folds": "leave-one-out" if self.folds is None else self.folds,
            "ridge": self.ridge_mode,
            "ridge_units": "lambda: |r|^2 + lambda n_rows |s x|^2, s = RMS displacement (mm) per unit parameter",
            "winner": self.winner,
            "winner_ridge": self.ridge,
            "table": [r.to_dict() for r in self.rows],
            "wall_s": self.wall_s,
            **({"left_out": self.left_out} if self.left_out else {}),
        }

    def lines(self) -> list[str]:
        """The console table."""
        folds = "leave-one-out" if self.folds is None else f"{self.folds}-fold"
        out = [f"model selection ({folds} cross-validation on the identification poses, ridge {self.ridge_mode}):",
               f"  {'model':28s} {'params':>6s} {'ident.':>6s} {'ridge':>8s} {'edof':>6s} {'CV rms mm':>10s} {'+- se':>8s} {'fit rms mm':>10s} {'misfit':>14s}"]
        for r in self.rows:
            misfit = "-" if r.sigma_ratio is None else f"{r.sigma_ratio:.3g}x p={r.p_value:.2g}"
            cv = "-" if r.cv_rms_mm is None else f"{r.cv_rms_mm:.5g}"
            ridge = "-" if r.ridge is None else f"{r.ridge:.3g}"
            edof = "-" if r.edof is None else f"{r.edof:.1f}"
            se = "-" if r.cv_se_mm is None else f"{r.cv_se_mm:.2g}"
            lowest = r.model == self.lowest and self.lowest != self.winner
            mark = " <- chosen" if r.model == self.winner else (" (lowest CV)" if lowest else (f" ({r.note})" if r.note else ""))
            out.append(f"  {r.model:28s} {r.n_params:6d} {r.identifiable:6d} {ridge:>8s} {edof:>6s} {cv:>10s} {se:>8s} {r.fit_rms_mm:10.5g} {misfit:>14s}{mark}")
        if self.lowest is not None and self.lowest != self.winner:
            out.append(f"  {self.winner} is the simplest model within one standard error of the lowest CV score ({self.lowest})")
        if self.left_out:
            out.append(f"  {self.left_out}")
        return out


def minimum_poses(folds: int | None, rank: int, n_targets: int = 1) -> int:
    """Fewest poses whose every training fold has more equations than ``rank`` (and at least k poses)."""
    n = max(2, folds or 2)
    while True:
        held = 1 if folds is None else math.ceil(n / folds)
        if 3 * n_targets * (n - held) > rank:
            return n
        n += 1


def select(
    robot: Robot, dataset: Dataset, *, models: list[str] | None = None, folds: int | None = DEFAULT_FOLDS, ridge="auto",
    seed: int = 0, noise: NoiseStatement | None = None, model_options: dict | None = None,
    estimate: tuple[str, ...] = (), fix=None, free=None,
) -> Selection:
    """Rank ``models`` (default ``candidate_names(robot)``) on ``dataset``; ridge 'auto', None (0) or a lambda >= 0.

    Raises InputError when the data are too few for the folds (the message gives the minimum).
    ``model_options``: ModelSpec.build options (payload_kg, mass_scale, compliance_joints) for the compliance variants.
    ``estimate``, ``fix``, ``free``: as for ``calibrate``; the frame blocks are fitted in every fold,
    never regularised (``ridge_basis``). The linear algebra runs on one BLAS thread, as a calibration's (models/threads.py).
    """
    with single_blas_thread():
        return _select(robot, dataset, models=models, folds=folds, ridge=ridge, seed=seed, noise=noise, model_options=model_options,
                       estimate=estimate, fix=fix, free=free)


def _select(robot, dataset, *, models, folds, ridge, seed, noise, model_options, estimate, fix, free) -> Selection:
    start = time.perf_counter()
    names = candidate_names(robot) if models is None else list(models)
    left_out = left_out_reason(robot, dataset) if models is None else None  # optim/coverage.py: no extrapolated joint terms
    if left_out:
        names = [n for n in names if not is_data_driven(n)]
    if dataset.targets_mm is not None and models is None:
        names = ["dh"]  # several targets per pose: the dh model only (optim/problem.py)
    ridge = parse_ridge(ridge) if isinstance(ridge, str) or ridge is None else parse_ridge(float(ridge))
    grid = np.array(RIDGE_GRID if ridge == "auto" else [0.0 if ridge is None else ridge])
    n_poses, k = dataset.n_poses, dataset.n_targets
    if folds is not None and n_poses < folds:
        raise InputError(f"--model auto with {folds}-fold cross-validation needs at least {folds} poses; the data have {n_poses}")
    pose_rows = np.arange(dataset.n) // k
    fold = fold_of_poses(n_poses, folds, seed)
    from .report import check_dataset  # the checks every calibration runs

    rows, refused = [], []
    for name in names:
        spec = get_model(name)
        model = spec.build(robot, meta=dataset.meta, **((model_options or {}) if spec.compliance else {}))
        try:
            problem = Problem.from_dataset(robot, dataset, model=model, estimate=tuple(estimate), fix=fix, free=free)
        except InputError as exc:  # e.g. a --fix pattern that names none of this model's parameters
            refused.append(exc)
            rows.append(Row(name, model.n_params, 0, None, None, None, math.nan, None, None, str(exc)))
            continue
        try:
            check_dataset(problem, dataset)
        except InputError as exc:
            refused.append(exc)
            rows.append(Row(name, problem.n_params, 0, None, None, None, math.nan, None, None, "too few poses for this model"))
            continue
        basis, penalised = ridge_basis(problem)
        fit = RidgeLeastSquares(0.0).solve(problem)  # plain least squares on the same basis as the folds
        lin = linearise(problem, fit.x, basis, basis_scale(problem, basis), penalised)
        pose_squared, determined = pose_squared_errors(lin, pose_rows, fold, grid)
        cv = np.where(determined, np.sqrt(pose_squared.sum(axis=1) / len(pose_rows)), np.inf)
        fit_rms = float(np.sqrt(np.mean(np.sum(problem.residuals(fit.x).reshape(-1, 3) ** 2, axis=1))))
        test = misfit_test(problem, fit.x, basis, noise) if noise is not None else None
        ratio, p = (test.sigma_ratio, test.p_value) if test is not None and test.tested else (None, None)
        if not np.isfinite(cv).any():
            need = minimum_poses(folds, int(basis.sum()), k)
            rows.append(Row(name, problem.n_params, int(basis.sum()), None, None, None, fit_rms, ratio, p, f"needs >= {need} poses unregularised"))
            continue
        best = int(np.argmin(cv))  # the first minimum: the weaker ridge, the simpler model on ties
        se = rms_standard_error(pose_squared[best], len(pose_rows))
        rows.append(Row(name, problem.n_params, int(basis.sum()), float(grid[best]), effective_dof(lin, float(grid[best])), float(cv[best]), fit_rms, ratio, p,
                        cv_se_mm=se))
    if len(refused) == len(rows):
        raise refused[0]
    scored = [r for r in rows if r.cv_rms_mm is not None]
    if not scored:
        sized = [r for r in rows if r.identifiable > 0]  # rows refused outright have no identifiable count
        if not sized:
            raise refused[0]
        smallest = min(sized, key=lambda r: r.identifiable)
        need = minimum_poses(folds, smallest.identifiable, k)
        how = "leave-one-out" if folds is None else f"{folds}-fold"
        raise InputError(
            f"--model auto with {how} cross-validation needs at least {need} poses (each training fold must identify the "
            f"{smallest.identifiable} parameters of {smallest.model}); the data have {n_poses} (or use --ridge auto)"
        )
    lowest, winner = one_standard_error_choice(scored)
    return Selection(tuple(rows), winner.model, winner.ridge, folds, "auto" if ridge == "auto" else "fixed", time.perf_counter() - start, lowest.model, left_out)


def one_standard_error_choice(scored: list[Row]) -> tuple[Row, Row]:
    """(lowest, chosen): the row of the lowest CV score, and the simplest row within one standard error of it.

    Simplest: fewest identifiable parameters (the rank L), then the lower CV score, then the
    candidate order. A richer model must beat a simpler one by more than the noise of the
    CV estimate itself to be chosen (the "one-standard-error rule" of cross-validation).
    """
    lowest = min(scored, key=lambda r: r.cv_rms_mm)  # the first minimum: the simpler model on exact ties
    limit = lowest.cv_rms_mm + (lowest.cv_se_mm or 0.0)
    within = [r for r in scored if r.cv_rms_mm <= limit]
    order = {id(r): k for k, r in enumerate(scored)}
    chosen = min(within, key=lambda r: (r.identifiable, r.cv_rms_mm, order[id(r)]))
    return lowest, chosen
