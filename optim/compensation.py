"""Compensation: joint commands that put the calibrated arm where the nominal model meant it to be.

Two forms (docs/workflow.md "from measurements to an accurate robot"):

- program filtering: nominal joint targets q_nom (what a program commands) -> corrected targets
  q_cal that give on the calibrated model what the nominal model gives at q_nom, for what the
  calibration determined (``Hold``): the position of the measured point, and the flange
  orientation only when held (the calibration measured it: full-pose rows, or three or more
  non-collinear targets; the CLI decides from the result). Among the commands that do it, the
  one of least joint change from q_nom in the metric |S (q - q_nom)| (``min_change``): S is 1
  per rad for a revolute joint and 1 / L per mm for a slide, L (``slide_mm_per_rad``) the mean
  lever arm of the revolute joints about the measured point, so a slide move costs what a joint
  move that carries the point as far costs. Without that choice a redundant arm (TIAGo: a torso
  slide and seven axes, 3 equations) is free to move its short-lever wrist joints or its slide
  far, as the damped solve's column scaling makes them cheap;
- target positions: p (N, 3) mm -> commands. A position leaves three degrees of freedom of a
  6-joint arm free; they are fixed by keeping the orientation of a *nominal solution*: given
  q_nom (the targets file's q columns, or else a nominal position-only solve from the home pose,
  then from seeded starts, damped least squares, which ends near its seed), the flange
  orientation the nominal model has there is kept and the pose is solved on the calibrated
  model, seeded from q_nom; a row no nominal solution serves is solved for its position alone
  (``compensate_targets``).

An arm of fewer than six joints (a SCARA, a slide and three axes) cannot hold both a position and
an orientation in general: both forms then solve the target position only.

The damped solve (``solve``) is Levenberg-Marquardt on the pose residual (position mm; orientation as a rotation
vector, rad, weighted by ROT_WEIGHT_MM so 1 mrad counts as 1 mm), vectorised over rows, with
central-difference Jacobians (the calibrated arm may include compliance, whose sag depends on q),
steps clipped to the joint ranges (rad; mm for a prismatic joint, whose finite-difference step is
then FD_STEP_RAD mm); it also finishes program rows the minimum-change solve does not reach. Per row a status: ``ok`` (|position| < TOL_MM and the
orientation within TOL_RAD), ``joint-limit`` (not reached with a joint on its range's end),
``unreachable`` (not reached at a stationary point), ``not-converged`` (still descending after
MAX_ITER steps). A row that is not ok never stops the others. Everything in rad / mm; the CLI speaks degrees (mm for a
prismatic joint's q, as every joint file, models/pose_files.py).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from calsim.models.calibrated import CalibratedArm
from calsim.models.transforms import placement, rotation_angles

ROT_WEIGHT_MM = 1000.0  # mm per rad in the pose residual
TOL_MM = 1e-6  # a reached position, mm
TOL_RAD = 1e-9  # a reached orientation, rad
MAX_ITER = 100  # damped steps per start
FD_STEP_RAD = 1e-7
MIN_DAMPING = 1e-7  # the damping never falls below this (times the floored scale): the normal matrix stays invertible
MAX_DAMPING = 1e10  # above it no step lowers the cost: a stationary point
STATIONARY_COS = 0.05  # |J^T r| below this times |J| |r|: no joint moves the point towards its target (unreachable)
SCALE_FLOOR = 1e-6  # a column's scale is at least this fraction of the largest
SEEDED_STARTS = 8  # position-only targets: seeded starts after the nominal solution and the home pose
START_SEED = 0  # their generator seed: the same starts for every row and every call (deterministic)
STATUSES = ("ok", "joint-limit", "unreachable", "not-converged")
POSE_JOINTS = 6  # an arm with fewer joints cannot hold a position and an orientation: position only
RCOND = 1e-9  # min_change: singular values below this fraction of the largest are a lost direction, not a step
STEP_TOL = 1e-9  # min_change: a reached row stops once its scaled step is below this (rad)
ACCEPT_MM = 1e-3  # min_change: a step is kept when it lowers the residual or leaves it below this (null-space steps)
HALVINGS = 8  # min_change: a step that raises the residual is halved at most this often
MIN_CHANGE_ITER = 50  # min_change steps per row
MIN_CHANGE_FD_STEP = 1e-5  # min_change's difference step (rad; mm): its null space, hence the optimum, is only as good as the Jacobian (rounding ~1e-16 |p| / step)


class Hold(enum.Enum):
    """What a program row holds of the nominal model's flange pose at q_nom."""

    POSITION = "position"  # the measured point's position (3 equations)
    POSE = "pose"  # and the flange orientation (6 equations; an arm of fewer than POSE_JOINTS joints: position only)


@dataclass(frozen=True)
class Commands:
    q_rad: np.ndarray  # (N, J) joint commands, rad
    status: tuple[str, ...]  # (N,) one of STATUSES
    position_error_mm: np.ndarray  # (N,) |reached - wanted| on the arm solved for
    orientation_error_rad: np.ndarray  # (N,) NaN for position-only solves


def nominal_arm(calibrated: CalibratedArm) -> CalibratedArm:
    """The nominal robot, rigid and without errors, at the calibration's registration (the estimated base
    block: so targets share the measurement frame); a model's own base error (joint-frames' f0) is not nominal."""
    j = calibrated.n_joints
    base = calibrated.registration  # the robot base frame in the measurement frame
    robot = calibrated.nominal
    if robot.has_base:  # as the world's b, inside the nominal base B: B E(b) = E(registration) B
        inner = np.linalg.inv(robot.base) @ placement(base) @ robot.base
        base = np.concatenate([inner[:3, 3], rotation_angles(inner[:3, :3])])
    return CalibratedArm(robot, np.zeros((j, 4)), base, np.zeros((j, 6)), name=robot.name)


def flange_poses(arm: CalibratedArm, q_rad) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) target positions mm and (N, 3, 3) flange rotations in the measurement frame."""
    f = arm.frames(q_rad)[:, -1]
    return f[:, :3, :3] @ arm.nominal.tool + f[:, :3, 3], f[:, :3, :3]


def _rotvec(rot: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors of (N, 3, 3) rotations (log map)."""
    skew = 0.5 * np.stack([rot[:, 2, 1] - rot[:, 1, 2], rot[:, 0, 2] - rot[:, 2, 0], rot[:, 1, 0] - rot[:, 0, 1]], axis=1)
    s = np.linalg.norm(skew, axis=1)
    c = np.clip(0.5 * (np.trace(rot, axis1=1, axis2=2) - 1.0), -1.0, 1.0)
    angle = np.arctan2(s, c)
    factor = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 1.0)
    return skew * factor[:, None]


def _residual(arm, q, position, rotation):
    p, r = flange_poses(arm, q)
    res = position - p
    if rotation is None:
        return res
    return np.concatenate([res, ROT_WEIGHT_MM * _rotvec(rotation @ np.transpose(r, (0, 2, 1)))], axis=1)


def solve(arm: CalibratedArm, position_mm, seed_rad, rotation=None) -> Commands:
    """Joint angles (N, J) reaching ``position_mm`` (N, 3) [and flange ``rotation`` (N, 3, 3)] on ``arm``, from ``seed_rad`` (N, J) or (J,).

    Damped least squares (Levenberg-Marquardt), each row on its own: a row stops when reached, when
    no step lowers its cost any more (a stationary point: ``unreachable``, or ``joint-limit`` with a
    joint on its range's end), or after MAX_ITER steps (``not-converged``). The damping is never
    below MIN_DAMPING of a floored scale, so the normal matrix stays positive definite even where the
    Jacobian loses rank (a wrist joint that does not move the target point, a stretched arm)."""
    position = np.atleast_2d(np.asarray(position_mm, float))
    n, j = len(position), arm.n_joints
    lower, upper = arm.nominal.limits.T
    q = np.clip(np.broadcast_to(np.asarray(seed_rad, float), (n, j)).copy(), lower, upper)
    with_rotation = rotation is not None
    rotation = None if rotation is None else np.broadcast_to(np.asarray(rotation, float), (n, 3, 3))
    res = _residual(arm, q, position, rotation)
    cost = np.sum(res**2, axis=1)
    damping = np.full(n, 1e-3)
    stalled = np.zeros(n, bool)
    active = ~_reached(res, with_rotation) & np.isfinite(cost)
    for _ in range(MAX_ITER):
        rows = np.flatnonzero(active)
        if not rows.size:
            break
        pos, rot = position[rows], None if rotation is None else rotation[rows]
        dq = _step(arm, q[rows], res[rows], pos, rot, damping[rows])
        trial = np.clip(q[rows] + dq, lower, upper)
        trial_res = _residual(arm, trial, pos, rot)
        trial_cost = np.sum(trial_res**2, axis=1)
        better = trial_cost < cost[rows]  # False for NaN: a step that left the arm's numbers is refused
        took = rows[better]
        q[took], res[took], cost[took] = trial[better], trial_res[better], trial_cost[better]
        damping[rows] = np.where(better, np.maximum(damping[rows] * 0.3, MIN_DAMPING), damping[rows] * 10.0)
        stalled[rows] = damping[rows] > MAX_DAMPING
        active[rows] = ~_reached(res[rows], with_rotation) & ~stalled[rows]
    reached = _reached(res, with_rotation)
    at_limit = np.any((q <= lower + 1e-9) | (q >= upper - 1e-9), axis=1)
    stationary = stalled | ~np.isfinite(cost)
    late = np.flatnonzero(~reached & ~stationary)
    if late.size:  # out of steps: stationary too when the residual is (nearly) orthogonal to every direction the arm moves
        jac = _jacobian(arm, q[late], position[late], None if rotation is None else rotation[late])
        grad = np.linalg.norm(np.einsum("nrk,nr->nk", jac, res[late]), axis=1)
        stationary[late] = grad <= STATIONARY_COS * np.linalg.norm(jac, axis=(1, 2)) * np.linalg.norm(res[late], axis=1)
    status = tuple(
        "ok" if ok else "joint-limit" if lim else "unreachable" if stop else "not-converged"
        for ok, lim, stop in zip(reached, at_limit, stationary)
    )
    orient = np.linalg.norm(res[:, 3:], axis=1) / ROT_WEIGHT_MM if with_rotation else np.full(n, np.nan)
    return Commands(q, status, np.linalg.norm(res[:, :3], axis=1), orient)


def _least_step(jz, z, res, free) -> np.ndarray:
    """(R, J) min_change step dz: z + dz = pinv(J_z free) (res + J_z z), the joints not ``free`` (R, J) held where they are."""
    jf = jz * free[:, None, :]
    u, sv, vt = np.linalg.svd(jf, full_matrices=False)
    kept = sv > RCOND * sv[:, :1]
    inv = np.where(kept, 1.0 / np.where(kept, sv, 1.0), 0.0)
    rhs = res + np.einsum("nrk,nk->nr", jf, z)
    return np.einsum("nik,ni,nri,nr->nk", vt, inv, u, rhs) - z * free


def _jacobian(arm, q, position, rotation, fd_step: float = FD_STEP_RAD) -> np.ndarray:
    """(R, 3 or 6, J) d reached / d q at q (R, J), central differences (the arm may sag: no closed form)."""
    r, j = q.shape
    jac = np.empty((r, 3 if rotation is None else 6, j))
    for k in range(j):
        step = np.zeros(j)
        step[k] = fd_step
        jac[:, :, k] = -(_residual(arm, q + step, position, rotation) - _residual(arm, q - step, position, rotation)) / (2 * fd_step)
    return jac


def _step(arm, q, res, position, rotation, damping) -> np.ndarray:
    """(R, J) damped Gauss-Newton steps at q (R, J): (JtJ + damping D) dq = Jt res, D the floored column scales."""
    r, j = q.shape
    jac = _jacobian(arm, q, position, rotation)
    jtj = np.einsum("nrk,nrl->nkl", jac, jac)
    grad = np.einsum("nrk,nr->nk", jac, res)
    scale = np.einsum("nkk->nk", jtj)
    floor = SCALE_FLOOR * np.max(scale, axis=1, keepdims=True) + 1e-12  # a column that moves nothing still gets damped
    normal = jtj + damping[:, None, None] * (np.eye(j) * np.maximum(scale, floor)[:, None, :])
    finite = np.all(np.isfinite(normal), axis=(1, 2)) & np.all(np.isfinite(grad), axis=1)
    dq = np.full((r, j), np.nan)  # a row whose Jacobian is not finite gets no step (NaN: refused by the cost test)
    if finite.any():
        dq[finite] = np.linalg.solve(normal[finite], grad[finite][..., None])[..., 0]
    return dq


def _reached(res: np.ndarray, with_rotation: bool) -> np.ndarray:
    ok = np.linalg.norm(res[:, :3], axis=1) < TOL_MM
    if with_rotation:
        ok &= np.linalg.norm(res[:, 3:], axis=1) / ROT_WEIGHT_MM < TOL_RAD
    return ok


def compensate_program(calibrated: CalibratedArm, q_nominal_rad, *, hold: Hold = Hold.POSE, slide_mm: float | None = None) -> Commands:
    """Corrected joint targets (N, J) for nominal targets q_nominal_rad (N, J) rad (mm for a slide).

    Each row holds what the nominal model gives at q_nom (``hold``: the measured point's position, and the
    flange orientation for Hold.POSE) and, among the commands that do, is the least change from q_nom in
    the metric of ``joint_scale`` (``slide_mm``: L, default ``slide_mm_per_rad``); a row the minimum-change
    solve does not reach is finished by the damped solve from q_nom (then nearest its seed, not least change)."""
    q_nom = np.atleast_2d(np.asarray(q_nominal_rad, float))
    position, rotation = flange_poses(nominal_arm(calibrated), q_nom)
    rotation = _kept(calibrated, rotation) if Hold(hold) is Hold.POSE else None
    out = min_change(calibrated, position, q_nom, rotation, joint_scale(calibrated, slide_mm))
    rows = np.flatnonzero([s != "ok" for s in out.status])
    if not rows.size:
        return out
    damped = solve(calibrated, position[rows], q_nom[rows], None if rotation is None else rotation[rows])
    q, status = out.q_rad.copy(), list(out.status)
    pos_err, rot_err = out.position_error_mm.copy(), out.orientation_error_rad.copy()
    for k, row in enumerate(rows):
        if damped.status[k] == "ok" or damped.position_error_mm[k] < pos_err[row]:
            q[row], status[row] = damped.q_rad[k], damped.status[k]
            pos_err[row], rot_err[row] = damped.position_error_mm[k], damped.orientation_error_rad[k]
    return Commands(q, tuple(status), pos_err, rot_err)


def _kept(calibrated: CalibratedArm, rotation: np.ndarray) -> np.ndarray | None:
    """The flange orientation to hold, or None for an arm of fewer than six joints (it cannot hold both)."""
    return rotation if calibrated.n_joints >= POSE_JOINTS else None


def slide_mm_per_rad(arm: CalibratedArm) -> float:
    """L, mm: the mean lever arm of the revolute joints (|d p / d q_k| of the measured point, mm per rad) on the
    nominal arm at the home pose; 1.0 for an arm without revolute joints. One rad of a typical joint then
    carries the point as far as L mm of a slide, and the metric S prices them alike."""
    nominal = nominal_arm(arm)
    home = home_pose(arm)[None]
    lever = np.linalg.norm(_jacobian(nominal, home, np.zeros((1, 3)), None)[0], axis=0)  # (J,) mm per unit of q
    revolute = ~np.asarray(arm.nominal.prismatic, bool)
    return float(lever[revolute].mean()) if revolute.any() else 1.0


def joint_scale(arm: CalibratedArm, slide_mm: float | None = None) -> np.ndarray:
    """(J,) S of the joint metric |S dq|: 1 per rad for a revolute joint, 1 / L per mm for a slide (L = ``slide_mm``
    or ``slide_mm_per_rad``)."""
    prismatic = np.asarray(arm.nominal.prismatic, bool)
    if not prismatic.any():
        return np.ones(arm.n_joints)
    length = slide_mm_per_rad(arm) if slide_mm is None else float(slide_mm)
    return np.where(prismatic, 1.0 / length, 1.0)


def min_change(arm: CalibratedArm, position_mm, reference_rad, rotation=None, scale=None) -> Commands:
    """The joint commands (N, J) nearest ``reference_rad`` (N, J) in |scale (q - reference)| among those reaching
    ``position_mm`` (N, 3) [and flange ``rotation`` (N, 3, 3)] on ``arm``; ``scale`` (J,), default ones.

    Gauss-Newton on the constraint with minimum-norm steps in z = scale (q - reference): with J_z = J / scale,
    z+ = pinv(J_z) (r + J_z z) reaches the linearised target and has the least |z+| of the steps that do. At a
    fixed point r = 0 and z = J_z^T lambda, the first-order condition of the constrained minimum. A step that
    raises the residual (above ACCEPT_MM) is halved; steps are clipped to the joint ranges. Rows are solved each
    on its own (batched); a row stops when reached with a step below STEP_TOL. Statuses as ``solve``'s."""
    position = np.atleast_2d(np.asarray(position_mm, float))
    n, j = len(position), arm.n_joints
    lower, upper = arm.nominal.limits.T
    ref = np.broadcast_to(np.asarray(reference_rad, float), (n, j))
    s = np.ones(j) if scale is None else np.asarray(scale, float)
    with_rotation = rotation is not None
    rotation = None if rotation is None else np.broadcast_to(np.asarray(rotation, float), (n, 3, 3))
    q = np.clip(ref.copy(), lower, upper)
    res = _residual(arm, q, position, rotation)
    active = np.all(np.isfinite(res), axis=1)
    for _ in range(MIN_CHANGE_ITER):
        rows = np.flatnonzero(active)
        if not rows.size:
            break
        pos, rot = position[rows], None if rotation is None else rotation[rows]
        jz = _jacobian(arm, q[rows], pos, rot, MIN_CHANGE_FD_STEP) / s
        z = (q[rows] - ref[rows]) * s
        dz = _least_step(jz, z, res[rows], np.ones(z.shape, bool))
        trial = q[rows] + dz / s
        pinned = ((q[rows] <= lower + 1e-12) & (trial < lower)) | ((q[rows] >= upper - 1e-12) & (trial > upper))
        if pinned.any():  # a joint on its range's end that the step pushes out stays there; the others make up for it
            dz = _least_step(jz, z, res[rows], ~pinned)
        norm = np.linalg.norm(res[rows], axis=1)
        done = np.zeros(len(rows), bool)
        for _halving in range(HALVINGS + 1):
            todo = np.flatnonzero(~done)
            if not todo.size:
                break
            trial = np.clip(q[rows[todo]] + dz[todo] / s, lower, upper)
            trial_res = _residual(arm, trial, pos[todo], None if rot is None else rot[todo])
            trial_norm = np.linalg.norm(trial_res, axis=1)
            good = trial_norm < np.maximum(norm[todo], ACCEPT_MM)  # False for NaN
            took = rows[todo[good]]
            q[took], res[took], done[todo[good]] = trial[good], trial_res[good], True
            dz[todo[~good]] *= 0.5
        small = np.linalg.norm(dz, axis=1) < STEP_TOL
        active[rows] = done & ~(small & _reached(res[rows], with_rotation))
    reached = _reached(res, with_rotation)
    at_limit = np.any((q <= lower + 1e-9) | (q >= upper - 1e-9), axis=1)
    status = tuple("ok" if ok else "joint-limit" if lim else "not-converged" for ok, lim in zip(reached, at_limit))
    orient = np.linalg.norm(res[:, 3:], axis=1) / ROT_WEIGHT_MM if with_rotation else np.full(n, np.nan)
    return Commands(q, status, np.linalg.norm(res[:, :3], axis=1), orient)


def home_pose(arm: CalibratedArm) -> np.ndarray:
    """(J,) the seed of nominal solves without a given solution: the middle of each joint's range."""
    return arm.nominal.limits.mean(axis=1)


def starts(arm: CalibratedArm) -> np.ndarray:
    """(1 + SEEDED_STARTS, J) starts of position-only solves: the home pose, then seeded poses inside the ranges
    (START_SEED: the same for every row and every call)."""
    lower, upper = arm.nominal.limits.T
    seeded = np.random.default_rng(START_SEED).uniform(lower, upper, (SEEDED_STARTS, arm.n_joints))
    return np.vstack([home_pose(arm), seeded])


def nominal_solution(calibrated: CalibratedArm, position_mm, seed_rad=None) -> Commands:
    """Position-only solve on the nominal model from ``seed_rad`` (default the home pose), damped least squares."""
    position = np.atleast_2d(np.asarray(position_mm, float))
    return solve(nominal_arm(calibrated), position, home_pose(calibrated) if seed_rad is None else seed_rad)


def compensate_targets(calibrated: CalibratedArm, position_mm, q_nominal_rad=None) -> tuple[Commands, Commands | None]:
    """Commands reaching target positions (N, 3) mm on the calibrated arm, a nominal solution's orientation kept.

    Each row is solved from more than one start until one ends ``ok``:
    1. a nominal solution: ``q_nominal_rad`` (N, J) when given, else the nominal position-only solve
       from the home pose, then from each seeded start (``starts``); its flange orientation is held
       and the pose solved on the calibrated arm from it;
    2. rows no nominal solution served: the position alone on the calibrated arm, from the given
       solution, the home pose and the seeded starts (the orientation is then the solver's).
    A row none reaches keeps the status of its closest attempt (``joint-limit``, ``unreachable``,
    ``not-converged``); it never fails the others. Deterministic: fixed starts, rows independent.
    Returns (commands, the first nominal solve, or None when ``q_nominal_rad`` was given)."""
    position = np.atleast_2d(np.asarray(position_mm, float))
    n, j = len(position), calibrated.n_joints
    nominal = nominal_arm(calibrated)
    given = None if q_nominal_rad is None else np.broadcast_to(np.asarray(q_nominal_rad, float), (n, j))
    q = np.zeros((n, j))
    status = ["not-converged"] * n
    pos_err, rot_err = np.full(n, np.inf), np.full(n, np.nan)

    def keep(rows, out: Commands):
        """Take a solve's rows where they are ok, or closer than the best attempt so far."""
        for k, row in enumerate(rows):
            if status[row] != "ok" and (out.status[k] == "ok" or out.position_error_mm[k] < pos_err[row]):
                q[row], status[row] = out.q_rad[k], out.status[k]
                pos_err[row], rot_err[row] = out.position_error_mm[k], out.orientation_error_rad[k]

    def pending():
        return np.array([r for r in range(n) if status[r] != "ok"], dtype=int)

    first = None
    nominal_starts = [given] if given is not None else []
    nominal_starts += [np.broadcast_to(s, (n, j)) for s in starts(calibrated)]
    for start in nominal_starts:
        rows = pending()
        if not rows.size:
            break
        if start is given:
            q_nom, served = given[rows], np.ones(len(rows), bool)
        else:
            solved = solve(nominal, position[rows], start[rows])
            first = solved if first is None else first  # the home-pose solve: every row
            q_nom, served = solved.q_rad, np.array([s == "ok" for s in solved.status])
        if not served.any():
            continue
        _, rotation = flange_poses(nominal, q_nom[served])
        keep(rows[served], solve(calibrated, position[rows[served]], q_nom[served], _kept(calibrated, rotation)))
    for start in ([given] if given is not None else []) + list(starts(calibrated)):
        rows = pending()
        if not rows.size:
            break
        seed = start[rows] if start is given else start
        keep(rows, solve(calibrated, position[rows], seed))
    return Commands(q, tuple(status), pos_err, rot_err), first
