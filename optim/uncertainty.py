"""Uncertainty of identified parameters and the held-out error it predicts.

Linearised least squares (e.g. Bard 1974, ch. 7; Hollerbach, Khalil & Gautier 2016, sec. 3.4):
near the estimate x the residuals are r(x + d) ~ r(x) + J_B d on the L identified (basis)
parameters, J_B (3N, L). With independent measurement noise of sigma per coordinate,

    Cov(x_B) = sigma^2 (J_B^T J_B)^-1,    sigma^2 estimated by |r(x)|^2 / (3N - L)

(dof = 3N - L, the residual degrees of freedom). The inverse is taken through the SVD of the
column-scaled J_B (scaled as in optim/identifiability.py), so a mm column and a rad column do
not spoil the conditioning. Intervals are two-sided 95 % with Student's t on dof degrees of
freedom, since sigma is estimated.

The basis parameters stand for the identifiable quantities of the identifiability report
(``identifiable_quantities``): the basis parameter b, estimated with the dependent parameters
held at zero, estimates e_b + sum_k C_bk e_k. Each quantity is a linear functional c @ e and
its variance is c_B^T Cov c_B; the labels are the report's ("dd2 + dd3", "da5 - 160*dtheta5").

Prediction. A parameter error d ~ N(0, Cov) moves a held-out target by J_val,B d, so the
model's position error at pose k has covariance J_k Cov J_k^T; its RMS over the poses is exact
from the traces, its mean and max (and the same with the held-out set's own measurement noise
added) are integrated by Monte Carlo over PREDICTION_DRAWS parameter draws from a fixed seed,
which makes the numbers reproducible: the draws are numerical integration, not an experiment.
What this leaves out: bias (dependent parameters held at zero at a perturbed geometry, model
mismatch such as gravity sag) and non-isotropic noise (the tracker model's disc-shaped errors):
sigma^2 (J^T J)^-1 assumes the same sigma on every coordinate.

Degenerate data give a report, not NaNs: no basis (rank 0) gives empty lists; no residual
degrees of freedom (3N <= L) gives sigma, std and intervals as None, with a note saying why.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
from scipy.special import stdtrit  # Student t quantile; scipy.stats costs ~0.5 s to import, this is the same function

from .identifiability import RANK_RTOL, compress_rows, identifiable_quantities
from .problem import Problem

LEVEL = 0.95  # two-sided interval level
PREDICTION_DRAWS = 400  # Monte Carlo draws for the mean / max of predicted held-out errors (~1 % error)
PREDICTION_SEED = 20240  # fixed: the draws integrate, they do not simulate an experiment


def basis_and_quantities(problem: Problem) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
    """(P,) bool basis among the free parameters and the L identifiable quantities (label, c (P,)).

    Judged at the nominal geometry, exactly as LevenbergMarquardt chooses what it estimates.
    """
    jac = problem.nominal_jacobian[:, problem.free]
    names = [n for n, f in zip(problem.names, problem.free) if f]
    basis_free, found = identifiable_quantities(jac, names, problem.length_mask[problem.free])
    free_idx = np.flatnonzero(problem.free)
    basis = np.zeros(problem.n_params, bool)
    basis[free_idx[basis_free]] = True
    quantities = []
    for label, c_free in found:
        c = np.zeros(problem.n_params)
        c[free_idx] = c_free
        quantities.append((label, c))
    return basis, quantities


@dataclass(frozen=True, eq=False)
class Uncertainty:
    names: tuple[str, ...]  # the L basis parameters, in parameter order
    basis: np.ndarray  # (P,) bool
    x: np.ndarray  # (P,) the estimate it was evaluated at
    covariance: np.ndarray  # (L, L) of the basis parameters, mm^2 / mm rad / rad^2; NaN if undefined
    sigma_mm: float  # noise sigma per coordinate (estimated unless given); NaN if no dof
    sigma_estimated: bool  # True: from the residuals; False: given
    dof: int  # 3N - L
    n_rows: int  # 3N
    quantities: tuple[tuple[str, np.ndarray], ...]  # (label, c (P,)) identifiable quantities
    notes: tuple[str, ...] = ()

    @property
    def defined(self) -> bool:
        return bool(np.all(np.isfinite(self.covariance)))

    @property
    def t_factor(self) -> float:
        """Half-width of the 95 % interval in standard deviations (Student t, or normal if sigma given)."""
        if not self.sigma_estimated:
            return float(stdtrit(np.inf, 0.5 + LEVEL / 2))
        return float(stdtrit(self.dof, 0.5 + LEVEL / 2)) if self.dof > 0 else math.nan

    @property
    def std(self) -> np.ndarray:
        """(L,) standard deviations of the basis parameters."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0.0, None)) if self.covariance.size else np.zeros(0)

    def quantity_values(self) -> np.ndarray:
        """(L,) the estimate of each identifiable quantity, c @ x."""
        return np.array([c @ self.x for _, c in self.quantities], dtype=float)

    def quantity_std(self) -> np.ndarray:
        """(L,) standard deviation of each identifiable quantity c @ e."""
        if not self.quantities:
            return np.zeros(0)
        cb = np.array([c[self.basis] for _, c in self.quantities])
        return np.sqrt(np.clip(np.sum((cb @ self.covariance) * cb, axis=1), 0.0, None))

    def predict(self, jacobian_val: np.ndarray, *, noise_mm: float = 0.0) -> dict:
        """Predicted error statistics on held-out poses, mm.

        jacobian_val: (M, 3, P) model Jacobian at the held-out poses, at the estimate;
        noise_mm: the held-out measurements' own isotropic noise sigma (0: compare with true
        positions). Returns mean_mm, rms_mm, max_mm (expected over the parameter error) and
        mean_mm_5_95 (the 5-95 % range of the held-out mean over parameter errors).
        """
        jac = np.asarray(jacobian_val, float)
        m = jac.shape[0]
        if not self.defined or m == 0 or not self.basis.any() or not math.isfinite(noise_mm):
            return {"mean_mm": None, "rms_mm": None, "max_mm": None, "mean_mm_5_95": None, "noise_mm": noise_mm}
        jv = jac[:, :, self.basis].reshape(3 * m, -1)
        exact_ms = float(np.sum((jv @ self.covariance) * jv)) / m  # mean over poses of tr(J_k Cov J_k^T)
        w, v = np.linalg.eigh(self.covariance)
        root = v * np.sqrt(np.clip(w, 0.0, None))  # Cov = root root^T
        rng = np.random.default_rng(PREDICTION_SEED)
        g = rng.standard_normal((PREDICTION_DRAWS, root.shape[1]))
        err = (g @ (jv @ root).T).reshape(PREDICTION_DRAWS, m, 3)
        err += noise_mm * rng.standard_normal(err.shape)
        norms = np.linalg.norm(err, axis=2)
        means = norms.mean(axis=1)
        return {
            "mean_mm": float(means.mean()),
            "rms_mm": math.sqrt(exact_ms + 3.0 * noise_mm**2),
            "max_mm": float(norms.max(axis=1).mean()),
            "mean_mm_5_95": [float(v) for v in np.percentile(means, [5, 95])],
            "noise_mm": float(noise_mm),
        }

    def to_dict(self) -> dict:
        """JSON-ready; undefined numbers (no residual degrees of freedom) are None."""
        half = self.t_factor * self.std
        qv, qs = self.quantity_values(), self.quantity_std()

        def entry(value, sd, half_width):
            ok = self.defined and math.isfinite(half_width)
            return {
                "estimate": float(value),
                "std": float(sd) if self.defined else None,
                "ci95": [float(value - half_width), float(value + half_width)] if ok else None,
            }

        est = self.x[self.basis]
        return {
            "method": "linearised least squares: sigma^2 (J_B^T J_B)^-1 on the identifiable basis, at the estimate",
            "sigma_mm": float(self.sigma_mm) if math.isfinite(self.sigma_mm) else None,
            "sigma_estimated": self.sigma_estimated,
            "dof": self.dof,
            "n_rows": self.n_rows,
            "rank": len(self.names),
            "level": LEVEL,
            "t_factor": self.t_factor if math.isfinite(self.t_factor) else None,
            "parameters": {n: entry(est[i], self.std[i], half[i]) for i, n in enumerate(self.names)},
            "combinations": {
                label: entry(qv[i], qs[i], self.t_factor * qs[i]) for i, (label, _) in enumerate(self.quantities)
            },
            "correlation": _correlation(self.covariance).tolist() if self.defined else None,
            "notes": list(self.notes),
        }


def _correlation(cov: np.ndarray) -> np.ndarray:
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    return np.where(np.outer(sd, sd) > 0, corr, 0.0)


def parameter_uncertainty(problem: Problem, x: np.ndarray, *, sigma_mm: float | None = None) -> Uncertainty:
    """Covariance of the identified basis parameters at the estimate x (P,).

    sigma_mm: known noise sigma per coordinate; default: estimated from the residuals at x
    (which then also carries any misfit, e.g. a swarm that has not converged).
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    basis, quantities = basis_and_quantities(problem)
    names = tuple(n for n, b in zip(problem.names, basis) if b)
    n_rows, n_basis = problem.n_residuals, int(basis.sum())
    dof = n_rows - n_basis
    notes = []
    whitened = problem.full_pose is not None  # the residual is divided by the stated noise already (optim/full_pose.py)
    if whitened and sigma_mm is not None:
        sigma_mm = 1.0  # the stated noise is in the weights
    if sigma_mm is None:
        if dof > 0:
            sigma = float(np.linalg.norm(problem.residuals(x)) / math.sqrt(dof))
        else:
            sigma = math.nan
            notes.append(
                f"no residual degrees of freedom: {problem.n_poses} poses give {n_rows} equations for {n_basis} "
                "identified parameters, so the noise level (and every standard deviation) cannot be estimated"
            )
    else:
        sigma = float(sigma_mm)
    cov = np.full((n_basis, n_basis), math.nan)
    if n_basis and math.isfinite(sigma):
        jac = problem.jacobian(x)[:, basis]
        scale = np.linalg.norm(jac, axis=0) / math.sqrt(problem.n_poses)
        _, s, vt = np.linalg.svd(compress_rows(jac) / np.where(scale > 0, scale, 1.0), full_matrices=False)  # s, V of J = those of R
        if np.all(scale > 0) and s[-1] > RANK_RTOL * s[0]:
            inv_scaled = (vt.T / s**2) @ vt
            cov = sigma**2 * inv_scaled / np.outer(scale, scale)
        else:
            notes.append("the basis columns are dependent at this estimate: the covariance is undefined")
    if whitened and math.isfinite(sigma):  # sigma was the ratio to the stated noise; report it as mm per position axis
        stated = float(np.sqrt(np.mean(1.0 / problem.full_pose.position_weight**2)))
        notes.append(f"full-pose rows, whitened by the stated noise: sigma_mm is {sigma:.4g} x the rms stated position sigma {stated:.4g} mm")
        sigma *= stated
    if n_basis == 0:
        notes.append("no parameter is identifiable from these poses")
        cov = np.zeros((0, 0))
    return Uncertainty(names, basis, x, cov, sigma, sigma_mm is None, dof, n_rows, tuple(quantities), tuple(notes))


def widened_range(mean_mm: float | None, range_mm, factor: float):
    """(lo, hi) = the 5-95 % range ``range_mm`` stretched ``factor`` times about ``mean_mm``, lo >= 0 (an error is a length)."""
    if mean_mm is None or range_mm is None:
        return range_mm
    lo, hi = range_mm
    return (max(0.0, mean_mm - factor * (mean_mm - lo)), mean_mm + factor * (hi - mean_mm))


def widen_under_misfit(validation, misfit: dict | None):
    """``validation`` (optim/records.py) with its sigma-hat prediction's ranges widened by sigma-hat / sigma when the misfit test flagged the fit.

    A flagged fit's residual is mostly what the model cannot express: it is correlated from
    pose to pose, so it does not average out over the held-out poses as independent noise does,
    and the range of the held-out mean drawn from sigma-hat (J^T J)^-1 is too narrow. Each half
    of the range, about the predicted mean, is stretched by the misfit's sigma-hat / sigma (> 1);
    ``widened_by`` records the factor. The stated-sigma prediction is left as it is: the test has
    rejected that sigma, so its range does not hold (docs/identification.md). Unflagged fits,
    or a record without a validation, come back unchanged.
    """
    from dataclasses import replace

    if validation is None or validation.predicted is None or not misfit or not misfit.get("tested"):
        return validation
    ratio, p = misfit.get("sigma_ratio"), misfit.get("p_value")
    if ratio is None or p is None or not (p < misfit.get("threshold", 0.0)) or not (math.isfinite(ratio) and ratio > 1.0):
        return validation
    pred = validation.predicted
    truth = pred.truth
    if truth is not None:
        truth = replace(truth, mean_mm_5_95=widened_range(truth.mean_mm, truth.mean_mm_5_95, ratio))
    pred = replace(pred, mean_mm_5_95=widened_range(pred.mean_mm, pred.mean_mm_5_95, ratio), truth=truth, widened_by=float(ratio))
    return replace(validation, predicted=pred)


def measurement_sigma(meta: dict | None) -> float | None:
    """The isotropic noise sigma a (simulated) dataset's sidecar states, else None."""
    noise = (meta or {}).get("noise")
    if isinstance(noise, dict) and noise.get("model") == "isotropic":
        value = noise.get("sigma_mm")
        if isinstance(value, (int, float)) and math.isfinite(value) and value >= 0:
            return float(value)
    return None


def quantity_unit(label: str) -> str:
    """Unit of an identifiable quantity, from its first parameter: rad for DH angles and ``*_rad``,
    µrad/(N m) for a joint compliance (``c<i>_urad_per_nm``, optim/idmodels/compliance.py), else mm.

    A combination is homogeneous (``da5 - 160*dtheta5`` is mm: 160 mm times rad), so its first term says.
    """
    first = re.split(r"[\s*+-]+", label.strip().lstrip("-"), maxsplit=1)[0]
    if first.endswith("_urad_per_nm"):
        return "µrad/(N m)"
    if first.endswith("_ppm_per_k"):
        return "ppm/K"
    return "rad" if re.fullmatch(r"d(alpha|theta)\d+", first) or first.endswith("_rad") else "mm"


def format_summary(record, limit: int = 40) -> str:
    """Plain-text lines for a calibration record's ``uncertainty`` block (optim/records.py): sigma, then each
    identifiable quantity with its standard deviation and 95 % interval (mm or rad, as the quantity)."""
    unc = record.uncertainty
    if not unc:
        return ""
    sigma = "n/a" if unc["sigma_mm"] is None else f"{unc['sigma_mm']:.4g} mm"
    lines = [f"uncertainty: sigma {sigma} (dof {unc['dof']}), 95 % intervals on {unc['rank']} identifiable quantities"]
    for label, e in list(unc["combinations"].items())[:limit]:
        unit = quantity_unit(label)
        if e["std"] is None:
            lines.append(f"  {label:20s} {e['estimate']: .4g} {unit}  (std undefined)")
        else:
            lines.append(f"  {label:20s} {e['estimate']: .4g} +- {e['std']:.2g} {unit:3s}  95 % [{e['ci95'][0]:.4g}, {e['ci95'][1]:.4g}]")
    lines += [f"  note: {n}" for n in unc["notes"]]
    val = record.validation
    pred = None if val is None else val.predicted
    if pred is not None and pred.mean_mm is not None:
        actual = val.truth or val
        key = "truth" if val.truth is not None else "measured"
        want = pred.truth if key == "truth" else pred
        at = " at the least-squares optimum" if unc.get("evaluated_at") else ""  # a polish (optim/covariance_point.py)
        lines.append(
            f"validation mean error ({key}): predicted{at} {want.mean_mm:.4g} mm "
            f"(5-95 %: {want.mean_mm_5_95[0]:.4g}-{want.mean_mm_5_95[1]:.4g}), actual {actual.mean_mm:.4g} mm"
        )
    return "\n".join(lines)
