"""The misfit test: does the model explain the data to within the stated measurement noise?

With independent Gaussian measurement noise of known covariance Sigma_k per measured point and
a model that contains the arm, the whitened residual e_k = Sigma_k^(-1/2) r_k of the weighted
least-squares fit has sum of squares

    chi2 = sum_k |e_k|^2 ~ chi-square(dof),    dof = 3N - L,

L the identifiable parameter count (the rank of the Jacobian, optim/identifiability.py). A model
that misses part of the arm (a tilt the DH table cannot hold, a gear error no model has, sag
without a compliance term) leaves a systematic residual on top of the noise, and chi2 grows
with N. The test reports sigma_ratio = sqrt(chi2 / dof) (sigma-hat / sigma: 1 within noise),
the upper-tail p-value P(chi-square(dof) >= chi2) and warns below P_THRESHOLD.

The statistic is evaluated at the weighted least-squares fit, reached from the estimate x by one
Gauss-Newton step in the whitened metric on the identifiable basis. For an LM fit under
isotropic noise the step is zero (x is that fit already); under the tracker's anisotropic noise
it turns the unweighted fit into the weighted one, whose chi2 has exactly the distribution
above (to first order); for a swarm that stopped short it tests the model rather than the
identifier (``sigma_ratio_at_estimate`` keeps the estimate's own figure).

Where the noise comes from (``noise_statement``), first match wins:
1. a sigma the user states (``calsim calibrate --noise-mm S``, ``calibrate(noise_mm=S)``);
2. a per-row sigma column of the dataset (``dataset.sigma_mm``, (N,) mm per axis, when present);
3. the sidecar's ``noise``: ``isotropic`` (sigma_mm per axis) or ``tracker`` (the range-dependent
   radial / transverse model of sim/noise.py, read from its coefficients and the sidecar's
   tracker position: Sigma_k = s_t^2 I + (s_r^2 - s_t^2) u u^T, u the line of sight).
Without any, or for noise-free data (sigma 0), there is no test (``tested`` False, a note says why).

What the test assumes: Gaussian noise, independent between points, with the stated covariance.
Gross errors (a sidecar ``outliers`` entry) break that: the test then reads them as misfit, and
a note says so; a robust identifier's discounted poses are left out (the caller passes the
inlier problem), and the exclusion trims the noise's tails, so p is then conservative (too
large), which a note says too. A stated sigma that is too small flags every model: the test
checks model and noise statement together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.special import chdtrc  # chi-square upper tail; scipy.stats costs ~0.5 s to import

from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError

from .problem import Problem
from .uncertainty import Uncertainty, measurement_sigma, parameter_uncertainty

P_THRESHOLD = 0.01  # warn below this p-value
MAX_STATED_MM = 1000.0  # a noise sigma above 1 m describes no measurement
MIN_STATED_MM = 1e-6  # nor one below a nanometre (the residual's squares would overflow long before)


@dataclass(frozen=True, eq=False)
class NoiseStatement:
    """Per measured point: radial and transverse sigma (mm) along / across the line of sight u."""

    source: str  # where it was stated (result.json's noise_source)
    radial_mm: np.ndarray  # (n,) sigma along u
    transverse_mm: np.ndarray  # (n,) sigma across u
    sight: np.ndarray | None = None  # (n, 3) unit lines of sight, base frame; None: isotropic

    @property
    def equivalent_sigma_mm(self) -> float:
        """Per-axis sigma with the same mean variance, mm."""
        return float(np.sqrt(np.mean((self.radial_mm**2 + 2.0 * self.transverse_mm**2) / 3.0)))

    @property
    def noise_free(self) -> bool:
        return bool(np.any(self.radial_mm <= 0) or np.any(self.transverse_mm <= 0))

    def _apply(self, v: np.ndarray, along: np.ndarray, across: np.ndarray) -> np.ndarray:
        """v (n, 3, ...) -> across * v + (along - across) (u . v) u, per point."""
        extra = (slice(None),) + (None,) * (v.ndim - 2)
        out = across[(slice(None), None) + extra[1:]] * v
        if self.sight is not None:
            u = self.sight[(slice(None), slice(None)) + extra[1:]]
            out = out + (along - across)[(slice(None), None) + extra[1:]] * np.sum(u * v, axis=1, keepdims=True) * u
        elif not np.array_equal(along, across):
            raise ValueError("anisotropic noise needs lines of sight")
        return out

    def subset(self, keep: np.ndarray) -> NoiseStatement:
        """The statement for the rows where keep (n,) is True (a robust fit's inliers)."""
        return replace(self, radial_mm=self.radial_mm[keep], transverse_mm=self.transverse_mm[keep], sight=None if self.sight is None else self.sight[keep])

    def whiten(self, v: np.ndarray) -> np.ndarray:
        """Sigma_k^(-1/2) v_k for v (n, 3) or (n, 3, L)."""
        return self._apply(np.asarray(v, float), 1.0 / self.radial_mm, 1.0 / self.transverse_mm)

    def colour(self, v: np.ndarray) -> np.ndarray:
        """Sigma_k^(1/2) v_k for v (n, 3) or (n, 3, L)."""
        return self._apply(np.asarray(v, float), self.radial_mm, self.transverse_mm)


def whitened_statement(problem: Problem) -> NoiseStatement:
    """Unit noise on the 2N triples of a full-pose problem's whitened residual; ``equivalent_sigma_mm`` 1 (dimensionless)."""
    ones = np.ones(problem.n_residuals // 3)
    return NoiseStatement("stated per-row noise of the full-pose rows (the fit's weights)", ones, ones)


def check_stated_sigma(value, option: str = "--noise-mm") -> float:
    """A stated sigma must be a finite number above 0 (and below 1 m); else an InputError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{option} states the measurement noise sigma per axis and must be a finite number above 0 mm, got {value!r}")
    if value > MAX_STATED_MM:
        raise InputError(f"{option} must be at most {MAX_STATED_MM:g} mm, got {value!r} (a noise sigma above 1 m describes no measurement)")
    if value < MIN_STATED_MM:
        raise InputError(f"{option} must be at least {MIN_STATED_MM:g} mm, got {value!r} (no instrument measures below a nanometre)")
    return float(value)


def row_sigmas(dataset: Dataset) -> np.ndarray | None:
    """(n,) per-row sigma (mm per axis) of a dataset with a sigma column, else None; bad entries: InputError."""
    sigma = getattr(dataset, "sigma_mm", None)
    if sigma is None:
        return None
    sigma = np.asarray(sigma, float).reshape(-1)
    if sigma.shape != (dataset.n,):
        raise InputError(f"the sigma column has {sigma.size} entries for {dataset.n} rows")
    if not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
        bad = int(np.flatnonzero(~(np.isfinite(sigma) & (sigma > 0)))[0])
        raise InputError(f"the sigma column must hold finite numbers above 0 mm; row {bad + 1} holds {sigma[bad]!r}")
    return sigma


def tracker_sigmas(noise: dict, tracker: dict | None, points_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(radial, transverse (n,) mm, sight (n, 3)) of a sidecar's ``tracker`` noise model, else None.

    sim/noise.py's TrackerNoise: MPE = A + B * range, sigma = MPE / 2, in um; range from the
    sidecar's tracker position to each (measured) point.
    """
    keys = ("transverse_a_um", "transverse_b_um_per_m", "radial_a_um", "radial_b_um_per_m")
    position = (tracker or {}).get("position_mm")
    if not all(isinstance(noise.get(k), (int, float)) and math.isfinite(noise[k]) and noise[k] >= 0 for k in keys):
        return None
    if not (isinstance(position, list) and len(position) == 3 and all(isinstance(v, (int, float)) for v in position)):
        return None
    line = np.asarray(points_mm, float) - np.asarray(position, float)
    distance = np.linalg.norm(line, axis=1)
    range_m = distance * 1e-3
    radial = (noise["radial_a_um"] + noise["radial_b_um_per_m"] * range_m) * 1e-3 / 2.0
    transverse = (noise["transverse_a_um"] + noise["transverse_b_um_per_m"] * range_m) * 1e-3 / 2.0
    return radial, transverse, line / np.where(distance > 0, distance, 1.0)[:, None]


def noise_statement(dataset: Dataset, stated_mm: float | None = None) -> tuple[NoiseStatement | None, str]:
    """The noise the test compares with, and a note (why there is none, or what it is)."""
    n = dataset.n
    if stated_mm is not None:
        s = np.full(n, check_stated_sigma(stated_mm))
        return NoiseStatement("stated (--noise-mm)", s, s), f"isotropic sigma {stated_mm:g} mm per axis, as stated"
    rows = row_sigmas(dataset)
    if rows is not None:
        return NoiseStatement("per-row sigma column", rows, rows), "per-row isotropic sigma from the dataset's sigma column"
    noise = dataset.meta.get("noise")
    sigma = measurement_sigma(dataset.meta)
    if sigma is not None:
        s = np.full(n, sigma)
        return NoiseStatement("sidecar (isotropic)", s, s), f"isotropic sigma {sigma:g} mm per axis, from the sidecar"
    if isinstance(noise, dict) and noise.get("model") == "tracker":
        found = tracker_sigmas(noise, dataset.meta.get("tracker"), dataset.points_mm)
        if found is not None:
            return NoiseStatement("sidecar (tracker model)", *found), "the laser-tracker noise model of the sidecar (radial / transverse, range dependent)"
    return None, "no measurement noise stated (no sidecar noise, no sigma column): give calsim calibrate --noise-mm S to test the fit"


@dataclass(frozen=True)
class Misfit:
    tested: bool
    noise_source: str | None
    dof: int
    chi2: float | None = None  # whitened residual sum of squares at the weighted least-squares fit
    sigma_ratio: float | None = None  # sqrt(chi2 / dof): sigma-hat / stated sigma
    p_value: float | None = None  # P(chi-square(dof) >= chi2)
    sigma_ratio_at_estimate: float | None = None  # the same figure at the estimate itself
    stated_sigma_mm: float | None = None  # per-axis equivalent of the stated noise
    notes: tuple[str, ...] = ()
    warning: str | None = None
    sigma_ratio_at_unweighted_minimum: float | None = None  # the figure where an unweighted least-squares fit ends (>= sigma_ratio)

    @property
    def flagged(self) -> bool:
        return self.tested and self.p_value is not None and self.p_value < P_THRESHOLD

    def to_dict(self) -> dict:
        return {
            "test": "chi-square of the whitened residual at the weighted least-squares fit, dof = 3N - rank",
            "assumes": "independent Gaussian measurement noise with the stated covariance",
            "tested": self.tested,
            "sigma_ratio": self.sigma_ratio,
            "p_value": self.p_value,
            "dof": self.dof,
            "noise_source": self.noise_source,
            "chi2": self.chi2,
            "sigma_ratio_at_estimate": self.sigma_ratio_at_estimate,
            **({} if self.sigma_ratio_at_unweighted_minimum is None else {"sigma_ratio_at_unweighted_minimum": self.sigma_ratio_at_unweighted_minimum}),
            "stated_sigma_mm": self.stated_sigma_mm,
            "threshold": P_THRESHOLD,
            "warning": self.warning,
            "notes": list(self.notes),
        }


def _after_step(jac: np.ndarray, r: np.ndarray) -> np.ndarray:
    """r minus its least-squares fit by the column-scaled jac (one Gauss-Newton step)."""
    scale = np.linalg.norm(jac, axis=0)
    js = jac / np.where(scale > 0, scale, 1.0)
    step, *_ = np.linalg.lstsq(js, r, rcond=None)
    return r - js @ step


def fit_residuals(problem: Problem, x: np.ndarray, basis: np.ndarray, noise: NoiseStatement) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Whitened residuals (3n,) at x, after one Gauss-Newton step on the weighted sum of squares, and after one on the
    *unweighted* sum (what lm and the other least-squares identifiers minimise: where such an identifier ends when it
    ends at its minimum), whitened alike. One residual and one Jacobian evaluation for the three. Full-pose rows are
    fitted whitened already (a unit statement): their unweighted step is the weighted one."""
    n = problem.n_residuals // 3  # points; full-pose rows: positions then orientations
    r = problem.residuals(x)
    rw = noise.whiten(r.reshape(n, 3)).reshape(-1)
    if not basis.any():
        return rw, rw, rw
    jac = problem.jacobian(x)[:, basis]
    jw = noise.whiten(jac.reshape(n, 3, -1)).reshape(3 * n, -1)
    weighted = _after_step(jw, rw)
    if problem.full_pose is not None:
        return rw, weighted, weighted
    return rw, weighted, noise.whiten(_after_step(jac, r).reshape(n, 3)).reshape(-1)


def misfit_test(
    problem: Problem, x: np.ndarray, basis: np.ndarray, noise: NoiseStatement | None, *, note: str = "",
    suggestion: str | None = None, meta: dict | None = None, robust: bool = False,
) -> Misfit:
    """The test on ``problem`` (the inliers, for a robust fit) at the estimate x (P,); basis (P,) bool."""
    x = np.asarray(x, float).reshape(-1)
    dof = problem.n_residuals - int(basis.sum())
    notes = [note] if note else []
    if problem.full_pose is not None:  # the same weights as the fit: the residual is whitened by the rows' stated noise
        noise = whitened_statement(problem)
        notes = [n for n in notes if not n.startswith("no measurement noise stated")]  # it is stated: in the rows' weights
        notes.append("full-pose rows: positions and orientations whitened by their stated sigmas, dof = 6N - rank; stated_sigma_mm 1 means unit whitened noise")
    if noise is not None and len(noise.radial_mm) != problem.n_residuals // 3:
        noise = None  # a robust fit's inliers: the statement is re-made for them by the caller
        notes.append("the noise statement does not match the rows fitted")
    if noise is None or noise.noise_free or dof <= 0:
        if noise is not None and noise.noise_free:
            notes.append("noise-free data (sigma 0): there is no noise to compare the residual with")
        if dof <= 0:
            notes.append(f"no residual degrees of freedom (3N = {3 * problem.n_poses}, rank {int(basis.sum())})")
        return Misfit(False, None if noise is None else noise.source, dof, notes=tuple(notes))
    rw, fitted, unweighted = fit_residuals(problem, x, basis, noise)
    chi2 = float(fitted @ fitted)
    if not (math.isfinite(chi2) and math.isfinite(float(rw @ rw))):  # sigmas far below the residual: no number to test
        notes.append("the whitened residual overflows at the stated noise: the sigmas are far below the residual; the test is not made")
        return Misfit(False, noise.source, dof, notes=tuple(notes))
    ratio = math.sqrt(chi2 / dof)
    p = float(chdtrc(dof, chi2))
    at_estimate = math.sqrt(float(rw @ rw) / dof)
    # an unweighted least-squares fit ends above the weighted minimum when the noise is not the same for every row
    # (the tracker model): "not at the minimum" compares it with its own minimum, whitened the same way
    own_minimum = max(ratio, math.sqrt(float(unweighted @ unweighted) / dof))
    if at_estimate > 1.1 * own_minimum and at_estimate > 1.0:
        notes.append(f"the estimate is not at the least-squares minimum: its own residual is {at_estimate:.3g}x the stated noise")
    if (meta or {}).get("outliers"):
        notes.append("the data hold gross errors (the sidecar's outliers): the test assumes Gaussian noise and reads them as misfit; use --robust")
    if robust:
        notes.append("computed on the robust fit's inliers; discounting the largest residuals trims the noise's tails, so p is conservative")
    warning = None
    if p < P_THRESHOLD:
        warning = (
            f"the model does not explain the data: residual {ratio:.3g}x the stated noise ({noise.source}, p = {p:.2g} "
            f"on {dof} degrees of freedom); "
            + ("try --model auto" if suggestion is None else f"try {suggestion}" if suggestion else "no registered model is richer: the residual holds effects no model contains")
        )
    return Misfit(True, noise.source, dof, chi2, ratio, p, at_estimate, noise.equivalent_sigma_mm, tuple(notes), warning, own_minimum)


def stated_uncertainty(unc: Uncertainty, problem: Problem, noise: NoiseStatement) -> Uncertainty | None:
    """``unc`` with the covariance the stated noise implies for the (unweighted) fit, else None.

    Cov = A^-1 J^T Sigma J A^-1, A = J^T J on the basis (the sandwich of an unweighted fit under
    the stated Sigma; sigma^2 A^-1 for isotropic sigma, as optim/uncertainty.py), column-scaled.
    """
    if problem.full_pose is not None:  # weighted fit already: the covariance at the stated noise is (J^T J)^-1 of the whitened J
        return parameter_uncertainty(problem, unc.x, sigma_mm=1.0)
    if noise.noise_free or len(noise.radial_mm) != problem.n_poses or not unc.basis.any():
        return None
    n = problem.n_poses
    jac = problem.jacobian(unc.x)[:, unc.basis]
    scale = np.linalg.norm(jac, axis=0)
    if not np.all(scale > 0):
        return None
    js = jac / scale
    _, s, vt = np.linalg.svd(js, full_matrices=False)
    if s[-1] <= 1e-10 * s[0]:
        return None
    inv = (vt.T / s**2) @ vt
    coloured = noise.colour(js.reshape(n, 3, -1)).reshape(3 * n, -1)
    cov = inv @ (coloured.T @ coloured) @ inv / np.outer(scale, scale)
    return replace(unc, covariance=cov, sigma_mm=noise.equivalent_sigma_mm, sigma_estimated=False)


def suggest_models(model_name: str) -> str:
    """What to try after a flagged fit of ``model_name``: automatic selection, then the models richer than it
    in the one order of richness (optim/idmodels, ``richer_models``); "" when none is richer."""
    from .idmodels import richer_models

    options = richer_models(model_name)
    if not options:
        return ""  # the richest registered model: nothing richer to try
    return f"--model auto (cross-validated choice), or a richer model: --model {' / '.join(options)}"


def held_out_at_stated(problem: Problem, x: np.ndarray, validation: Dataset, unc: Uncertainty) -> dict:
    """The held-out prediction (as result.json's ``validation.predicted``) with the parameter covariance ``unc``."""
    held_out = problem.for_dataset(validation)
    jac = held_out.position_jacobian(x)
    noise = measurement_sigma(validation.meta)
    out = unc.predict(jac, noise_mm=unc.sigma_mm if noise is None else noise)
    out["noise_source"] = "validation sidecar" if noise is not None else "the stated sigma"
    out["truth"] = {k: v for k, v in unc.predict(jac).items() if k != "noise_mm"}
    return out


def format_misfit(record) -> str:
    """Console lines for a calibration record's ``misfit`` block and the stated-sigma prediction (optim/records.py)."""
    m = record.misfit
    if not m:
        return ""
    if not m["tested"]:
        return "misfit test: not run (" + "; ".join(m["notes"]) + ")"
    # the figures only: the conclusion is the calibration's one verdict line (optim/verdict.py), printed last
    lines = [
        f"misfit test: residual {m['sigma_ratio']:.3g}x the stated noise ({m['noise_source']}, sigma {m['stated_sigma_mm']:.3g} mm) "
        f"at the least-squares fit, p = {m['p_value']:.3g} on {m['dof']} dof (threshold {m['threshold']:g})"
    ]
    lines += [f"  note: {n}" for n in m["notes"]]
    val = record.validation
    hat, stated = (None, None) if val is None else (val.predicted, val.predicted_at_stated_sigma)
    if hat and stated and hat.truth is not None and stated.truth is not None and hat.truth.mean_mm is not None and stated.truth.mean_mm is not None:
        lines.append(
            f"predicted held-out mean error (truth): {stated.truth.mean_mm:.4g} mm at the stated sigma, "
            f"{hat.truth.mean_mm:.4g} mm at sigma-hat (estimated from the residuals, which a misfit or an unconverged fit inflates)"
        )
    elif hat and stated and hat.mean_mm is not None and stated.mean_mm is not None:
        lines.append(
            f"predicted held-out mean error (measured): {stated.mean_mm:.4g} mm at the stated sigma, "
            f"{hat.mean_mm:.4g} mm at sigma-hat (estimated from the residuals)"
        )
    return "\n".join(lines)
