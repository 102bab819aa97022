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

Estimated base / tool frames (optim/frames.py) are registration, not arm: they are left out of the
norm. Every direction they can explain is theirs (base yaw, not dtheta1; base z, not dd1; the tool
offset, not the last link's lengths), and the arm's parameters carry only what no frame
correction can make. Per step, with Q_F an orthonormal basis of the frame columns' span and
P = I - Q_F Q_F^T, the arm's step is the one above on P J_arm (the arm columns with everything a
frame can do removed), and the frame blocks take the rest of the residual by least squares. At
the fixed point the arm's z lies in the row space of P J_arm: the smallest arm correction that,
with *some* frame placement, predicts the identified points. The frame blocks' own Jacobian is
exact at every step, so a placement far from nominal (the prior registration is metres and tens
of degrees away; the correction may take up several mrad from the arm) is followed, not
linearised once. The answer does not depend on where the tracker stood: moving every measurement
by one rigid motion G turns the frame columns' span and the arm columns by G's rotation alike, so
P J_arm keeps its singular values and right vectors, and the arm's fixed point is the same.

The predictions on the identification poses are kept to ~1e-12 mm (checked, tests); on other
poses they change only at second order in the removed null-space part (e.g. dd2 <-> dd3 once the
axes are not exactly parallel), which ``MinimumNorm.held_out_shift_mm`` lets a caller measure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.models.calibrated import CalibratedArm
from calsim.models.threads import single_blas_thread
from calsim.models.transforms import placement, rotation_angles

from .identifiability import COMPRESS_ROWS, RANK_RTOL, _column_scales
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
    """x (P,) moved to the minimum scaled norm of the arm's parameters with the same predictions on ``problem``'s poses.

    ``rank``: directions kept, frame blocks included; default the rank of the scaled Jacobian at the
    current point (RANK_RTOL, as the identifiability report): at an identified x an exact dependency
    of the nominal geometry (dd2 = dd3) may have become a weak but real one the fit relies on.
    Only ``problem.free`` parameters move: the ``--fix``'ed ones keep their value (nominal, 0).
    Estimated frame blocks are not in the norm: they explain all they can (module docstring).
    Its linear algebra runs on one BLAS thread, as the calibration's (models/threads.py)."""
    with single_blas_thread():
        return _minimum_norm(problem, x, rank)


def _minimum_norm(problem: Problem, x, rank: int | None) -> MinimumNorm:
    x0 = np.asarray(x, float).reshape(-1)
    target = problem.predict(x0).reshape(-1)
    x = x0.copy()
    frame = np.arange(x.size) >= problem.model.n_params  # the base / tool blocks follow the model's parameters
    it = 0
    for it in range(1, MAX_ITER + 1):
        jac = problem.position_jacobian(x).reshape(-1, problem.n_params)  # the points' (full-pose rows: their unwhitened positions)
        scale, observed = _column_scales(jac, problem.length_mask)
        obs = np.flatnonzero(observed & problem.free & ~frame)  # a --fix'ed parameter never moves (it stays at nominal)
        frm = np.flatnonzero(observed & problem.free & frame)
        x[~observed & problem.free & ~frame] = 0.0  # no effect on the data at all: nominal
        if obs.size + frm.size == 0:
            break
        r = target - problem.predict(x).reshape(-1)
        step = _arm_and_frame_step(jac[:, obs] / scale[obs], jac[:, frm] / scale[frm], x[obs] * scale[obs], r, rank)
        z_new, dzf = step
        dz = z_new - x[obs] * scale[obs]
        x[obs] = z_new / scale[obs]
        x[frm] += dzf / scale[frm]
        size = max(1.0, float(np.max(np.abs(z_new), initial=0.0)), float(np.max(np.abs(x[frm] * scale[frm]), initial=0.0)))
        if max(float(np.max(np.abs(dz), initial=0.0)), float(np.max(np.abs(dzf), initial=0.0))) < STEP_TOL * size:
            break
    kept = float(np.max(np.abs(problem.predict(x).reshape(-1) - target), initial=0.0))
    return MinimumNorm(x, kept, it)


def _arm_and_frame_step(js_arm, js_frame, z, r, rank):
    """One step: (the arm's new scaled values (A,), the frame blocks' scaled step (F,)).

    js_arm (3N, A), js_frame (3N, F): scaled Jacobian columns (mm per scaled unit); z (A,) the
    arm's scaled values; r (3N,) the residual to the identified predictions, mm.

    A tall system (more than COMPRESS_ROWS rows) is first reduced to the R factor of
    [js_arm js_frame r] = Q R: every quantity below is an inner product of those columns (the
    singular values and right vectors, P J_arm, U^T r), which R keeps exactly, so the step is
    the same up to rounding at O(3N (A+F+1)^2) for one QR instead of three SVDs of 3N rows.
    Small systems (every shipped test case) take the direct path, bit for bit as before."""
    if len(r) > COMPRESS_ROWS and len(r) > js_arm.shape[1] + js_frame.shape[1] + 1:
        a, f = js_arm.shape[1], js_frame.shape[1]
        packed = np.linalg.qr(np.hstack([js_arm, js_frame, r[:, None]]), mode="r")
        js_arm, js_frame, r = packed[:, :a], packed[:, a : a + f], packed[:, a + f]
    s_all = np.linalg.svd(np.hstack([js_arm, js_frame]), compute_uv=False)
    floor = RANK_RTOL * s_all[0]
    q_f = np.zeros((len(r), 0))
    if js_frame.shape[1]:
        u_f, s_f, vt_f = np.linalg.svd(js_frame, full_matrices=False)
        k_f = int(np.sum(s_f > floor))
        u_f, s_f, v_f = u_f[:, :k_f], s_f[:k_f], vt_f[:k_f].T
        q_f = u_f
    # the arm's columns without anything a frame correction can do (P J_arm; exactly J_arm without frames)
    m = js_arm - q_f @ (q_f.T @ js_arm) if q_f.shape[1] else js_arm
    z_new = z
    if js_arm.shape[1]:
        u, s, vt = np.linalg.svd(m, full_matrices=False)
        keep = int(np.sum(s > floor)) if rank is None else max(0, min(rank - q_f.shape[1], s.size))
        u, s, v = u[:, :keep], s[:keep], vt[:keep].T
        z_new = v @ (v.T @ z) + v @ ((u.T @ r) / s)  # u lies outside the frames' span: u^T r = u^T P r
    if not q_f.shape[1]:
        return z_new, np.zeros(js_frame.shape[1])
    rest = r - js_arm @ (z_new - z)
    return z_new, v_f @ ((u_f.T @ rest) / s_f)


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
