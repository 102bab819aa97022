"""Compensation: joint commands that put the calibrated arm where the nominal model meant it to be.

Two forms (docs/workflow.md "from measurements to an accurate robot"):

- program filtering: nominal joint targets q_nom (what a program commands) -> corrected targets
  q_cal with the *same flange pose* on the calibrated model as the nominal model gives at q_nom:
  position of the target point and orientation of the flange (6 equations, 6 unknowns);
- target positions: p (N, 3) mm -> commands. A position leaves three degrees of freedom of a
  6-joint arm free; they are fixed by keeping the orientation of the *nominal solution*: given
  q_nom (the targets file's q columns, or else a nominal position-only solve from the home pose,
  damped least squares, which ends near its seed), the flange orientation the nominal model has
  there is kept and the pose is solved on the calibrated model, seeded from q_nom.

An arm of fewer than six joints (a SCARA, a slide and three axes) cannot hold both a position and
an orientation in general: both forms then solve the target position only, from the same seed.
An arm with more (a torso slide and a 7-axis arm) holds both; the damped solve ends near its seed.

The solve is Levenberg-Marquardt on the pose residual (position mm; orientation as a rotation
vector, rad, weighted by ROT_WEIGHT_MM so 1 mrad counts as 1 mm), vectorised over rows, with
central-difference Jacobians (the calibrated arm may include compliance, whose sag depends on q),
steps clipped to the joint ranges (rad; mm for a prismatic joint, whose finite-difference step is
then FD_STEP_RAD mm). Per row a status: ``ok`` (|position| < TOL_MM and the
orientation within TOL_RAD), ``joint-limit`` (not reached with a joint on its range's end),
``unreachable`` (not reached otherwise). Everything in rad / mm; the CLI speaks degrees (mm for a
prismatic joint's q, as every joint file, models/pose_files.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.models.calibrated import CalibratedArm
from calsim.models.transforms import placement, rotation_angles

ROT_WEIGHT_MM = 1000.0  # mm per rad in the pose residual
TOL_MM = 1e-6  # a reached position, mm
TOL_RAD = 1e-9  # a reached orientation, rad
MAX_ITER = 100
FD_STEP_RAD = 1e-7
STATUSES = ("ok", "joint-limit", "unreachable")
POSE_JOINTS = 6  # an arm with fewer joints cannot hold a position and an orientation: position only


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
    """Joint angles (N, J) reaching ``position_mm`` (N, 3) [and flange ``rotation`` (N, 3, 3)] on ``arm``, from ``seed_rad``."""
    position = np.atleast_2d(np.asarray(position_mm, float))
    q = np.clip(np.atleast_2d(np.asarray(seed_rad, float)).copy(), *arm.nominal.limits.T)
    lower, upper = arm.nominal.limits.T
    n, j = q.shape
    damping = np.full(n, 1e-3)
    res = _residual(arm, q, position, rotation)
    cost = np.sum(res**2, axis=1)
    for _ in range(MAX_ITER):
        jac = np.empty((n, res.shape[1], j))
        for k in range(j):
            step = np.zeros(j)
            step[k] = FD_STEP_RAD
            jac[:, :, k] = -(_residual(arm, q + step, position, rotation) - _residual(arm, q - step, position, rotation)) / (2 * FD_STEP_RAD)  # d reached / d q
        jtj = np.einsum("nrk,nrl->nkl", jac, jac)
        grad = np.einsum("nrk,nr->nk", jac, res)
        scale = np.einsum("nkk->nk", jtj)
        dq = np.linalg.solve(jtj + damping[:, None, None] * (np.eye(j) * np.maximum(scale, 1e-9)[:, None, :]), grad[..., None])[..., 0]
        trial = np.clip(q + dq, lower, upper)
        trial_res = _residual(arm, trial, position, rotation)
        trial_cost = np.sum(trial_res**2, axis=1)
        better = trial_cost < cost
        q[better], res[better], cost[better] = trial[better], trial_res[better], trial_cost[better]
        damping = np.where(better, damping * 0.3, damping * 10.0)
        if np.all(_reached(res, rotation is not None)) or np.all(damping > 1e12):
            break
    reached = _reached(res, rotation is not None)
    at_limit = np.any((q <= lower + 1e-12) | (q >= upper - 1e-12), axis=1)
    status = tuple("ok" if ok else ("joint-limit" if lim else "unreachable") for ok, lim in zip(reached, at_limit))
    orient = np.linalg.norm(res[:, 3:], axis=1) / ROT_WEIGHT_MM if rotation is not None else np.full(n, np.nan)
    return Commands(q, status, np.linalg.norm(res[:, :3], axis=1), orient)


def _reached(res: np.ndarray, with_rotation: bool) -> np.ndarray:
    ok = np.linalg.norm(res[:, :3], axis=1) < TOL_MM
    if with_rotation:
        ok &= np.linalg.norm(res[:, 3:], axis=1) / ROT_WEIGHT_MM < TOL_RAD
    return ok


def compensate_program(calibrated: CalibratedArm, q_nominal_rad) -> Commands:
    """Corrected joint targets: the flange pose the nominal model gives at q_nominal_rad (N, J), on the calibrated arm."""
    q_nom = np.atleast_2d(np.asarray(q_nominal_rad, float))
    position, rotation = flange_poses(nominal_arm(calibrated), q_nom)
    return solve(calibrated, position, q_nom, _kept(calibrated, rotation))


def _kept(calibrated: CalibratedArm, rotation: np.ndarray) -> np.ndarray | None:
    """The flange orientation to hold, or None for an arm of fewer than six joints (it cannot hold both)."""
    return rotation if calibrated.n_joints >= POSE_JOINTS else None


def home_pose(arm: CalibratedArm) -> np.ndarray:
    """(J,) the seed of nominal solves without a given solution: the middle of each joint's range."""
    return arm.nominal.limits.mean(axis=1)


def nominal_solution(calibrated: CalibratedArm, position_mm, seed_rad=None) -> Commands:
    """Position-only solve on the nominal model from ``seed_rad`` (default the home pose), damped least squares."""
    position = np.atleast_2d(np.asarray(position_mm, float))
    seed = np.broadcast_to(home_pose(calibrated) if seed_rad is None else seed_rad, (len(position), calibrated.n_joints))
    return solve(nominal_arm(calibrated), position, seed)


def compensate_targets(calibrated: CalibratedArm, position_mm, q_nominal_rad=None) -> tuple[Commands, Commands | None]:
    """Commands reaching target positions (N, 3) mm on the calibrated arm, the nominal solution's orientation kept.

    ``q_nominal_rad`` (N, J): the nominal solutions to start from; default solved (``nominal_solution``).
    Returns (commands, the nominal solve or None). Rows whose nominal solve failed keep its status."""
    position = np.atleast_2d(np.asarray(position_mm, float))
    first = None
    if q_nominal_rad is None:
        first = nominal_solution(calibrated, position)
        q_nominal_rad = first.q_rad
    q_nom = np.atleast_2d(np.asarray(q_nominal_rad, float))
    _, rotation = flange_poses(nominal_arm(calibrated), q_nom)
    out = solve(calibrated, position, q_nom, _kept(calibrated, rotation))
    if first is not None:
        status = tuple(s if f == "ok" else f for s, f in zip(out.status, first.status))
        out = Commands(out.q_rad, status, out.position_error_mm, out.orientation_error_rad)
    return out, first
