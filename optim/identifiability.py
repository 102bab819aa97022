"""Identifiability of the DH error parameters from target-position measurements.

The question answered here: given the poses of a data set, which error parameters (or which
combinations of them) do the measurements determine, and how well? The answer comes from the
identification Jacobian J, (N, 3, P) or (3N, P): the derivative of the N measured target
positions (mm) with respect to the P error parameters (mm or rad, docs/design.md order).

Column scaling. Rank and conditioning are only meaningful once the columns are comparable: a mm
column and a rad column differ by a lever arm of ~1000 mm, and the raw condition number would
mostly measure the choice of units. Every column j is divided by

    scale_j = |J_j| / sqrt(N)   (the RMS over the poses of the target displacement per unit of
                                 parameter j: mm/mm for lengths, mm/rad for angles)

so every scaled column has norm sqrt(N). Why this choice:
- it is column equilibration, which by van der Sluis' theorem gives a condition number within a
  factor sqrt(P) of the smallest one any diagonal (i.e. change-of-units) scaling can reach, so the
  reported conditioning is a property of the poses, not of mm vs rad (or m vs mm, deg vs rad);
- the length columns of a DH Jacobian are unit vectors at every pose (x_i or z_{i-1}), so their
  scale is exactly 1: length parameters stay in mm, and each angle is measured through its own
  RMS lever arm (a data-derived characteristic length, mm/rad). One scaled unit of any parameter
  moves the target by 1 mm RMS over the pose set, and s / sqrt(N) reads as RMS mm at the target;
- the norm is sqrt(N) rather than 1 so that singular values grow with the amount of data, as the
  observability indices assume: O1's 1/sqrt(m) then makes it independent of the pose count.
Rank itself does not depend on any nonzero column scaling; the scaling decides how tolerances
are read and which parameters the pivoted QR prefers.

Zero columns (the target on a joint axis at every pose: dalpha6, dtheta6 for the flange centre)
cannot be scaled; a column is unobservable when its scale is below ZERO_RTOL times the largest
scale among the columns of the same unit (comparing a lever arm with a unit vector would mix
units). Such parameters have no effect on the measurements at all.

Rank tolerance. A singular value of the scaled Jacobian counts when it exceeds RANK_RTOL = 1e-9
times the largest. Exact dependencies (dd2 = dd3 for parallel axes, a joint that never moves,
repeated poses) leave singular values at 1e-16..1e-15 relative (rounding); the weakest genuine
directions of random pose sets of this arm are at 2e-2 relative or above (measured, 20 poses,
seeds 0-4). 1e-9 sits more than five decades from either. Note the rank is that of the
Jacobian at the given error vector: at a perturbed error vector an exact dependency of the
nominal geometry (e.g. parallel axes, dd2 = dd3) may become a weak one of about the size of the
misalignment, and the rank rises.

Basis and combinations. The identifiable basis is chosen by QR with column pivoting
(Businger-Golub) on the scaled Jacobian; ties of the pivot norm (dd2 vs dd3, whose columns are
equal) go to the lower parameter index so the choice is reproducible and base-side parameters
stay in the basis. Every other observable column is a combination of basis columns,
J_D = J_B C, so the data determine exactly the L = rank quantities y_b = e_b + sum_k C_bk e_k, one
per basis parameter b. Those that absorb a dependent parameter are reported as readable
combinations, scaled so that their first length parameter has coefficient 1 (the combination is
then in mm), e.g. "dd2 + dd3", "da5 - 160*dtheta5", "dd5 + 160*dalpha5" (kr10-paper, d6 = 160).

Observability indices, on the scaled Jacobian restricted to the basis, singular values
s_1 >= ... >= s_L, m = 3N measurement rows: O1 = (s_1...s_L)^(1/L) / sqrt(m) (Borm & Menq 1991),
O2 = s_L / s_1 (inverse condition number), O3 = s_L (minimum singular value),
O4 = s_L^2 / s_1 (noise amplification index, Nahvi & Hollerbach 1996), O5 = 1 / sum(1/s_i)
(Sun & Hollerbach 2008). Larger is better for all five.

Degenerate data (one pose, repeated poses, a joint that never moves, no poses at all) give a
report like any other: a lower rank, the lost parameters named. With rank 0 the condition
number is inf and the indices are 0; ``to_dict`` writes a non-finite condition number as null.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from calsim.models import kinematics
from calsim.models.error_sets import length_mask as dh_length_mask
from calsim.models.error_sets import param_names
from calsim.models.robot import Robot

RANK_RTOL = 1e-9  # singular values below this fraction of the largest are exact dependencies
ZERO_RTOL = 1e-9  # column scales below this fraction of the largest of the same unit are zero
TIE_RTOL = 1e-9  # pivot norms this close count as a tie, broken towards the lower index
COEF_DIGITS = 6  # significant digits of the coefficients in readable combinations
COMPRESS_ROWS = 3000  # Jacobians taller than this (1,000 poses) are analysed through their R factor


@dataclass(frozen=True)
class IdentifiabilityReport:
    rank: int  # rank of the scaled identification Jacobian
    n_params: int  # P
    names: tuple[str, ...]  # all parameter names, in order
    identifiable: tuple[str, ...]  # the basis chosen by pivoted QR, in parameter order
    dependent: tuple[str, ...]  # all others (P - rank of them), unobservable ones included
    unobservable: tuple[str, ...]  # zero columns: no effect on the measurements at all
    combinations: tuple[str, ...]  # identifiable combinations that absorb dependent parameters
    condition_number: float  # s_1 / s_L of the scaled Jacobian on the basis; inf if rank 0
    singular_values: tuple[float, ...]  # s_1..s_L of the scaled Jacobian on the basis
    observability: dict[str, float] = field(hash=False)  # O1..O5, see the module docstring
    basis_mask: tuple[bool, ...]  # (P,) True for the basis parameters
    column_scale: tuple[float, ...] = ()  # (P,) RMS target displacement per unit, mm/mm or mm/rad
    n_rows: int = 0  # m = 3N measurement rows

    @property
    def mask(self) -> np.ndarray:
        """(P,) bool array, True for the identifiable basis."""
        return np.array(self.basis_mask, dtype=bool)

    def to_dict(self) -> dict:
        """JSON-ready: plain lists, floats and None (for a non-finite condition number)."""
        cond = self.condition_number
        return {
            "rank": self.rank,
            "n_params": self.n_params,
            "n_rows": self.n_rows,
            "names": list(self.names),
            "identifiable": list(self.identifiable),
            "dependent": list(self.dependent),
            "unobservable": list(self.unobservable),
            "combinations": list(self.combinations),
            "condition_number": float(cond) if math.isfinite(cond) else None,
            "singular_values": [float(s) for s in self.singular_values],
            "observability": {k: float(v) for k, v in self.observability.items()},
            "basis_mask": [bool(b) for b in self.basis_mask],
            "column_scale": [float(s) for s in self.column_scale],
        }


@dataclass(frozen=True, eq=False)
class _Analysis:
    """The numbers behind a report, shared by the projector and the error measures."""

    scale: np.ndarray  # (P,) column scales (0 for unobservable columns)
    observed: np.ndarray  # (P,) bool, nonzero columns
    basis: np.ndarray  # (L,) parameter indices of the basis, ascending
    coeffs: np.ndarray  # (L, P) identifiable combinations y = coeffs @ e, physical units
    basis_singular: np.ndarray  # (L,) singular values of the scaled basis columns
    row_space: np.ndarray  # (L, n_observed) orthonormal rows spanning the scaled row space
    n_rows: int


def _as_rows(jacobian) -> np.ndarray:
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim == 3 and jac.shape[1] == 3:
        jac = jac.reshape(-1, jac.shape[2])
    if jac.ndim != 2:
        raise ValueError(f"jacobian must be (N, 3, P) or (3N, P), got shape {np.shape(jacobian)}")
    if not np.all(np.isfinite(jac)):
        raise ValueError("jacobian has non-finite entries")
    return jac


def _check_mask(mask, n_params: int) -> np.ndarray:
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (n_params,):
        raise ValueError(f"length_mask must be ({n_params},), got {mask.shape}")
    return mask


def compress_rows(jac: np.ndarray) -> np.ndarray:
    """J itself, or for a tall J (more than COMPRESS_ROWS rows) its (P, P) R factor, J = QR.

    Everything ``_analyse`` computes depends on J only through J^T J = R^T R: column norms, the
    singular values and right singular vectors, the pivoted-QR residual norms, the least-squares
    coefficients of the dependent columns. The Householder QR is one O(m P^2) pass; the SVD and
    the Gram-Schmidt pivoting then cost O(P^3) instead of O(m P^2) each (20,000 poses: 60,000 rows).
    Small Jacobians (every shipped case) take the direct path, unchanged bit for bit. Any
    question about J that is answered through J^T J alone can be asked of the result.
    """
    if jac.shape[0] <= COMPRESS_ROWS or jac.shape[0] <= jac.shape[1]:
        return jac
    return np.linalg.qr(jac, mode="r")


def _column_scales(jac: np.ndarray, mask: np.ndarray, n_rows: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    n_points = max((jac.shape[0] if n_rows is None else n_rows) / 3.0, 1.0)
    scale = np.linalg.norm(jac, axis=0) / math.sqrt(n_points)
    observed = np.zeros(scale.shape, dtype=bool)
    for unit in (True, False):  # compare within one unit only: mm/mm with mm/mm, mm/rad with mm/rad
        group = mask == unit
        if group.any():
            observed[group] = scale[group] > ZERO_RTOL * scale[group].max()
    return np.where(observed, scale, 0.0), observed


def _pivoted_qr_basis(cols: np.ndarray, rank: int) -> list[int]:
    """First ``rank`` pivots of Businger-Golub QR on ``cols`` (m, k), ties to the lower index.

    LAPACK's geqp3 breaks exact ties by rounding noise; equal columns (dd2, dd3) are common here,
    so the pivot is chosen explicitly.
    """
    residual = cols.copy()
    chosen: list[int] = []
    for _ in range(rank):
        norms = np.linalg.norm(residual, axis=0)
        norms[chosen] = -1.0
        j = int(np.flatnonzero(norms >= norms.max() * (1.0 - TIE_RTOL))[0])
        q = residual[:, j] / norms[j]
        for _ in range(2):  # Gram-Schmidt twice is enough for orthogonality to rounding
            residual -= np.outer(q, q @ residual)
        chosen.append(j)
    return chosen


def _analyse(jacobian, length_mask) -> _Analysis:
    jac = _as_rows(jacobian)
    n_rows, n_params = jac.shape
    mask = _check_mask(length_mask, n_params)
    jac = compress_rows(jac)  # same analysis, P rows instead of 3N when the data are many
    scale, observed = _column_scales(jac, mask, n_rows)
    obs = np.flatnonzero(observed)
    scaled = jac[:, obs] / scale[obs]
    if scaled.size:
        _, s_all, vt = np.linalg.svd(scaled, full_matrices=False)
        rank = int(np.sum(s_all > RANK_RTOL * s_all[0])) if s_all[0] > 0 else 0
    else:
        vt, rank = np.zeros((0, obs.size)), 0
    basis_local = sorted(_pivoted_qr_basis(scaled, rank))
    basis = obs[basis_local]
    basis_scaled = scaled[:, basis_local]
    # J_D = J_B C in scaled coordinates; back in physical units C_bk = C_s,bk * scale_k / scale_b
    coeffs = np.zeros((rank, n_params))
    coeffs[np.arange(rank), basis] = 1.0
    if rank:
        dep_local = sorted(set(range(obs.size)) - set(basis_local))
        c_scaled = np.linalg.lstsq(basis_scaled, scaled[:, dep_local], rcond=None)[0]
        c_scaled[np.abs(c_scaled) <= RANK_RTOL * max(1.0, np.abs(c_scaled).max(initial=0.0))] = 0.0
        dep = obs[dep_local]
        coeffs[:, dep] = c_scaled * scale[dep][None, :] / scale[basis][:, None]
        basis_singular = np.linalg.svd(basis_scaled, compute_uv=False)
    else:
        basis_singular = np.zeros(0)
    return _Analysis(scale, observed, basis, coeffs, basis_singular, vt[:rank], n_rows)


def _normalised(row: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, int]:
    """A combination scaled so its first length parameter has coefficient 1 (it then reads in mm),
    and the index of that unit term; without lengths the basis parameter keeps coefficient 1."""
    lengths = np.flatnonzero((row != 0) & mask)
    if lengths.size:
        return row / row[lengths[0]], int(lengths[0])
    return row, int(np.flatnonzero(np.isclose(row, 1.0))[0])


def _label(row: np.ndarray, names: Sequence[str], mask: np.ndarray) -> str:
    """'dd5 + 160*dalpha5': the unit term first, then the others in parameter order."""
    row, lead = _normalised(row, mask)
    text = names[lead]
    for k in np.flatnonzero(row):
        if k != lead:
            coef = f"{abs(row[k]):.{COEF_DIGITS}g}"
            text += f" {'-' if row[k] < 0 else '+'} {names[k] if coef == '1' else f'{coef}*{names[k]}'}"
    return text


def observability_indices(singular_values: np.ndarray, n_rows: int) -> dict[str, float]:
    """O1..O5 from the singular values s_1..s_L of the scaled basis columns (0 for all if L = 0)."""
    s = np.sort(np.asarray(singular_values, dtype=float))[::-1]
    if s.size == 0 or s[-1] <= 0:
        return {f"O{i}": 0.0 for i in range(1, 6)}
    return {
        "O1": float(np.exp(np.mean(np.log(s))) / math.sqrt(n_rows)),  # Borm & Menq 1991
        "O2": float(s[-1] / s[0]),
        "O3": float(s[-1]),
        "O4": float(s[-1] ** 2 / s[0]),  # Nahvi & Hollerbach 1996
        "O5": float(1.0 / np.sum(1.0 / s)),  # Sun & Hollerbach 2008
    }


def analyse(jacobian: np.ndarray, names: Sequence[str], length_mask: np.ndarray) -> IdentifiabilityReport:
    """Identifiability report of a position Jacobian.

    jacobian: (N, 3, P) or (3N, P), mm of target position per unit of parameter (mm or rad);
    names: P parameter names; length_mask: (P,) True where the parameter is a length in mm.
    ``dependent`` lists every parameter outside the basis (P - rank of them), the unobservable
    ones included, so it is what result.json's ``identifiability.dependent`` should hold.
    """
    analysis = _analyse(jacobian, length_mask)
    names = tuple(str(n) for n in names)
    n_params = analysis.scale.size
    if len(names) != n_params:
        raise ValueError(f"{len(names)} names for {n_params} parameters")
    mask = np.asarray(length_mask, dtype=bool)
    in_basis = np.zeros(n_params, dtype=bool)
    in_basis[analysis.basis] = True
    combos = tuple(_label(row, names, mask) for row in analysis.coeffs if np.count_nonzero(row) > 1)
    s = analysis.basis_singular
    return IdentifiabilityReport(
        rank=int(analysis.basis.size),
        n_params=n_params,
        names=names,
        identifiable=tuple(names[k] for k in analysis.basis),
        dependent=tuple(names[k] for k in np.flatnonzero(~in_basis)),
        unobservable=tuple(names[k] for k in np.flatnonzero(~analysis.observed)),
        combinations=combos,
        condition_number=float(s[0] / s[-1]) if s.size and s[-1] > 0 else math.inf,
        singular_values=tuple(float(v) for v in s),
        observability=observability_indices(s, analysis.n_rows),
        basis_mask=tuple(bool(b) for b in in_basis),
        column_scale=tuple(float(v) for v in analysis.scale),
        n_rows=analysis.n_rows,
    )


def robot_jacobian(robot: Robot, q_rad: np.ndarray, errors=None) -> np.ndarray:
    """(N, 3, 4J) identification Jacobian of ``robot`` (its tool offset) at ``errors`` (default 0)."""
    q = np.asarray(q_rad, dtype=float)
    if q.ndim != 2 or q.shape[1] != robot.n_joints:
        raise ValueError(f"q must be (N, {robot.n_joints}) rad, got {q.shape}")
    errors = np.zeros(robot.n_params) if errors is None else np.asarray(errors, dtype=float).reshape(-1)
    if q.shape[0] == 0:
        return np.zeros((0, 3, robot.n_params))
    return kinematics.jacobian(robot, errors, q)


STRUCTURE_POSES = 40  # random configurations that probe what an arm's geometry allows at all


def structural_configurations(robot: Robot, n_poses: int = STRUCTURE_POSES) -> np.ndarray:
    """(n_poses, J) joint configurations uniform in the joint limits, rad, from a fixed seed.

    The rank of the Jacobian over them is the structural rank: what positions of this arm can
    identify at all, whatever the pose set (kinematics only, no simulator, no collision check).
    """
    limits = robot.limits
    return np.random.default_rng(0).uniform(limits[:, 0], limits[:, 1], (n_poses, robot.n_joints))


def analyse_robot(robot: Robot, q_rad: np.ndarray, errors=None) -> IdentifiabilityReport:
    """Identifiability of ``robot``'s 4J error parameters from positions measured at q_rad (N, J) rad.

    The Jacobian is taken at the error vector ``errors`` ((4J,) or (J, 4); default zeros, the
    nominal geometry) with the robot's tool offset as the target.
    """
    jac = robot_jacobian(robot, q_rad, errors)
    return analyse(jac, param_names(robot.n_joints), dh_length_mask(robot.n_joints))


def row_space_projector(jacobian: np.ndarray, length_mask: np.ndarray) -> np.ndarray:
    """(P, P) projector onto the identifiable part of a parameter vector, physical units.

    In scaled coordinates x_s = scale * x it is the orthogonal projector V_L V_L^T onto the row
    space of the scaled Jacobian; mapped back it is diag(1/scale) V_L V_L^T diag(scale) (zero on
    unobservable parameters). It removes exactly the null space of J and keeps J @ (P @ e) = J @ e:
    what remains is the part of a parameter error the measurements can see, represented by the
    smallest vector in the scaled metric (each unit = 1 mm RMS at the target).
    """
    return _projector(_analyse(jacobian, length_mask))


def identifiable_quantities(jacobian, names: Sequence[str], length_mask) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
    """The basis and the L quantities the data determine.

    Returns the basis parameter indices (L,), ascending (the report's ``identifiable``), and one
    (label, c) per basis parameter b, in the same order, with c (P,) such that the quantity is
    c @ e: e_b plus the dependent parameters it absorbs, labelled and scaled as in the report
    ("dd2 + dd3", "dd5 + 160*dalpha5"). An estimator that holds the dependent parameters at zero
    estimates the quantity c @ e by c @ x.
    """
    mask = _check_mask(length_mask, _as_rows(jacobian).shape[1])
    analysis = _analyse(jacobian, mask)
    return analysis.basis.copy(), _functionals(analysis, [str(n) for n in names], mask)


def _functionals(analysis: _Analysis, names: Sequence[str], mask: np.ndarray) -> list[tuple[str, np.ndarray]]:
    return [(_label(row, names, mask), _normalised(row, mask)[0]) for row in analysis.coeffs]


def _projector(analysis: _Analysis) -> np.ndarray:
    obs = np.flatnonzero(analysis.observed)
    sc = analysis.scale[obs]
    projector = np.zeros((analysis.scale.size,) * 2)
    v = analysis.row_space
    projector[np.ix_(obs, obs)] = (v.T @ v) * sc[None, :] / sc[:, None]
    return projector


def identifiable_error(estimate, truth, jacobian, length_mask, *, names: Sequence[str] | None = None) -> dict:
    """The error of an estimate restricted to what the data determine.

    estimate, truth: (P,) or (J, 4) error vectors / tables (mm, rad); jacobian (N, 3, P) or
    (3N, P) mm per unit (at the truth or the nominal); length_mask (P,); names default to the DH names
    da1..ddJ when P is a multiple of 4, else p1..pP. Returns, JSON-ready:
      rms_length_mm, max_length_mm, rms_angle_rad, max_angle_rad: over the length / angle
        entries of projector @ (estimate - truth) (see ``row_space_projector``);
      rms_position_mm: sqrt(mean over poses of |J (estimate - truth)|^2), the first-order effect of
        the error on the measured points, which no choice of representative changes;
      per_combination: {label: error} for each of the L identifiable quantities (a basis
        parameter, or the combination it absorbs, labelled and scaled as in the report), mm if
        the combination contains a length parameter, else rad.
    """
    delta = np.asarray(estimate, dtype=float).reshape(-1) - np.asarray(truth, dtype=float).reshape(-1)
    jac = _as_rows(jacobian)
    mask = _check_mask(length_mask, jac.shape[1])
    if delta.shape != (jac.shape[1],):
        raise ValueError(f"estimate - truth must have {jac.shape[1]} entries, got {delta.shape}")
    if names is None:
        n = jac.shape[1]
        names = param_names(n // 4) if n % 4 == 0 else [f"p{k + 1}" for k in range(n)]
    analysis = _analyse(jac, mask)
    seen = _projector(analysis) @ delta
    lengths, angles = seen[mask], seen[~mask]
    moved = jac @ delta
    n_points = max(jac.shape[0] / 3.0, 1.0)
    per_combination = {label: float(row @ delta) for label, row in _functionals(analysis, names, mask)}
    return {
        "rms_length_mm": float(np.sqrt(np.mean(lengths**2))) if lengths.size else 0.0,
        "max_length_mm": float(np.max(np.abs(lengths), initial=0.0)),
        "rms_angle_rad": float(np.sqrt(np.mean(angles**2))) if angles.size else 0.0,
        "max_angle_rad": float(np.max(np.abs(angles), initial=0.0)),
        "rms_position_mm": float(np.sqrt(np.sum(moved**2) / n_points)),
        "per_combination": per_combination,
    }


def analyse_model(model, q_rad: np.ndarray, x=None) -> IdentifiabilityReport:
    """Identifiability of an identification model's parameters (optim/idmodels) from positions at q_rad (N, J) rad.

    The Jacobian is taken at x (default zeros, the nominal robot) with the robot's tool offset.
    """
    q = np.asarray(q_rad, dtype=float)
    x = np.zeros(model.n_params) if x is None else np.asarray(x, dtype=float).reshape(-1)
    jac = model.jacobian(x, q) if len(q) else np.zeros((0, 3, model.n_params))
    return analyse(jac, model.names, model.length_mask)
