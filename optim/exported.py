"""The calibration as the arm it exports: the minimum-norm solution, written in the world's convention.

An identifier may end anywhere along the directions the data do not determine (a pso-aco run left
dalpha6 at the box's edge, +2.86 deg, for a target on the J6 axis): harmless for the measured
point, wrong for any other tool. ``minimum_norm`` moves x, without changing its predictions on the
identification poses, to the smallest vector in the scaled parameter space of
optim/identifiability.py (one scaled unit moves the target by 1 mm RMS): nominal where the data
say nothing, the identifiable combinations kept.

Method: in scaled coordinates z = scale * x (unobservable columns set to 0), Gauss-Newton on the
constraint "predictions = those of x" with the minimum-norm step, restricted to the top L = rank
singular directions of the scaled Jacobian at the current point:

    z <- V_L V_L^T z + V_L S_L^-1 U_L^T (f(x_identified) - f(x))

At the fixed point the residual is zero and z lies in the row space (no null-space component).
Only the free parameters (``Problem.free``, ``--fix`` / ``--free``) take part: the fixed ones stay
at nominal, and the minimum norm is over the free ones.
The predictions on the identification poses are kept to ~1e-12 mm (checked, tests); on other
poses they change only at second order in the removed null-space part (e.g. dd2 <-> dd3 once the
axes are not exactly parallel), which ``MinimumNorm.held_out_shift_mm`` lets a caller measure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.models.calibrated import CalibratedArm
from calsim.models.transforms import placement, rotation_angles

from .identifiability import RANK_RTOL, _column_scales
from .idmodels.gravity import GravityModel
from .problem import Problem

MAX_ITER = 30
STEP_TOL = 1e-12  # stop when the scaled step is this small relative to z (rounding level)


@dataclass(frozen=True)
class MinimumNorm:
    x: np.ndarray  # (P,) the minimum-norm parameter vector
    kept_mm: float  # max |prediction change| on the identification poses, mm
    iterations: int


def minimum_norm(problem: Problem, x, rank: int | None = None) -> MinimumNorm:
    """x (P,) moved to the minimum scaled norm with the same predictions on ``problem``'s poses.

    ``rank``: directions kept; default the rank of the scaled Jacobian at the current point
    (RANK_RTOL, as the identifiability report): at an identified x an exact dependency of the
    nominal geometry (dd2 = dd3) may have become a weak but real one the fit relies on.
    Only ``problem.free`` parameters move: the ``--fix``'ed ones keep their value (nominal, 0)."""
    x0 = np.asarray(x, float).reshape(-1)
    target = problem.predict(x0).reshape(-1)
    x = x0.copy()
    it = 0
    for it in range(1, MAX_ITER + 1):
        jac = problem.jacobian(x)
        scale, observed = _column_scales(jac, problem.length_mask)
        obs = np.flatnonzero(observed & problem.free)  # a --fix'ed parameter never moves (it stays at nominal)
        x[~observed & problem.free] = 0.0  # no effect on the data at all: nominal
        if obs.size == 0:
            break
        js = jac[:, obs] / scale[obs]
        u, s, vt = np.linalg.svd(js, full_matrices=False)
        keep = int(np.sum(s > RANK_RTOL * s[0])) if rank is None else rank
        u, s, v = u[:, :keep], s[:keep], vt[:keep].T
        z = x[obs] * scale[obs]
        r = target - problem.predict(x).reshape(-1)
        z_new = v @ (v.T @ z) + v @ ((u.T @ r) / s)
        x[obs] = z_new / scale[obs]
        if np.max(np.abs(z_new - z)) < STEP_TOL * max(1.0, float(np.max(np.abs(z_new), initial=0.0))):
            break
    kept = float(np.max(np.abs(problem.predict(x).reshape(-1) - target), initial=0.0))
    return MinimumNorm(x, kept, it)


def arm_from_problem(problem: Problem, x, *, not_determined=(), name: str = "") -> CalibratedArm:
    """The arm ``problem``'s model describes at x (P,): model terms, frame blocks and compliance composed."""
    x = np.asarray(x, float).reshape(-1)
    model = problem.model
    terms = model.world_terms(problem.model_part(x))
    base = placement(terms["base"])
    registration = np.zeros(6)
    frames = problem.frames
    nominal = problem.robot
    if frames.n_extra:
        if frames.plate:
            from calsim.files.exceptions import InputError

            raise InputError("the target plate's estimated placement has no single tool to export; export a calibration with one target per pose")
        rot, trans, tool = frames.placement(model, x)
        outer = np.eye(4)
        outer[:3, :3], outer[:3, 3] = rot, trans
        base = outer @ base
        registration = np.concatenate([outer[:3, 3], rotation_angles(outer[:3, :3])])
        nominal = nominal.with_tool(tool)
    gravity = (base @ np.linalg.inv(placement(terms["base"])))[:3, :3] @ np.array([0.0, 0.0, -1.0])  # the base frame's -z, measurement frame
    if nominal.has_base and frames.n_extra:  # the world's b sits inside the nominal base B: B E(b) = outer B E(b_model)
        base = np.linalg.inv(nominal.base) @ outer @ nominal.base @ placement(terms["base"])
    base6 = np.concatenate([base[:3, 3], rotation_angles(base[:3, :3])])
    compliance = masses = lumped = None
    if hasattr(model, "compliance") and hasattr(model, "masses"):
        compliance, masses = model.compliance(problem.model_part(x)), model.masses
    if isinstance(model, GravityModel):  # +gravity: its lumped theta, after the geometric part
        lumped = problem.model_part(x)[model.n_geometric :]
    fields = {"compliance_urad_per_nm": compliance, "masses": masses, "gravity_terms_urad": lumped}
    if hasattr(model, "arm_terms"):  # chained modifiers state their own fields (optim/idmodels/chain.py, thermal.py)
        fields.update(model.arm_terms(problem.model_part(x)))
    return CalibratedArm(nominal, terms["dh_errors"], base6, terms["placements"], model=model.name, not_determined=tuple(not_determined),
                         name=name, gravity=gravity, registration=registration, **fields)


def exported_arm(calibration, *, minimum: bool = True) -> tuple[CalibratedArm, MinimumNorm | None]:
    """The arm a ``Calibration`` exports: at the minimum-norm solution (default) or at its x as identified."""
    problem, report = calibration.problem, calibration.identifiability
    not_determined = tuple(report.dependent)
    if not minimum:
        return arm_from_problem(problem, calibration.x, not_determined=not_determined), None
    best = minimum_norm(problem, calibration.x)
    return arm_from_problem(problem, best.x, not_determined=not_determined), best
