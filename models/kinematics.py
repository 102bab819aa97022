"""Forward kinematics of a DH arm, vectorised over parameter batches and poses.

Standard DH: ``T_i = Rz(theta_off_i + dtheta_i + s_i q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``.
Modified (Craig) DH, a robot file's ``convention = "modified"``:
``T_i = Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i)``, where row i's (a, alpha) are Craig's
(a_{i-1}, alpha_{i-1}). Lengths in mm, angles in rad. Parameter vectors are error vectors (the
deviation from the nominal table, docs/design.md order); ``errors`` of shape (P, 4J) is a batch.

The target position needs no 4x4 products: walking from the tool back to the base, each link
maps a point v to ``Rz(theta) (Rx(alpha) v + (a, 0, d))``, about twenty flops. The angle sum is
split as cos(theta0 + q) = cos theta0 cos q - sin theta0 sin q, so no trigonometry is evaluated
per (particle, pose) pair. The loop over (particle, pose) runs compiled (numba, models/dh_kernels.py:
vectorised over poses, parallel over parameter vectors for large batches); `frames` is the
plain numpy 4x4 version used for drawing, the Jacobian and as the reference in tests. Modified-DH
arms, and joint angles that differ per parameter vector (``walk_positions``, used by the
compliance models), take a numpy path; the compiled standard-DH path is untouched.

Prismatic joints (``Joint.kind``): q_i (mm) slides d, ``d_i + s_i q_i``, while theta_i stays at
its offset; a robot with any prismatic joint takes the numpy walk ``_sliding_walk`` (either
convention), so the compiled revolute kernels are unchanged. A robot's ``base`` (DH frame 0 in
the robot base frame, models/robot.py; the identity for DH files without [base]) is applied
here and nowhere else in the kinematics: positions and frames are returned in the robot base
frame, and the distance objectives map the measured points into DH frame 0 once instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from . import dh_kernels, threads
from .robot import Robot


@dataclass(frozen=True, eq=False)
class PoseSet:
    """Joint configurations prepared for repeated evaluation.

    q: (N, J) joint variables, rad; cos, sin: (N, J) of the signed variable s_i q_i.
    shift: (N, 3) where row n's target lies relative to the tool offset, DH frame J, mm (zeros
    unless a pose is measured at several targets: one row per (pose, target)).
    """

    q: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    shift: np.ndarray

    @property
    def n(self) -> int:
        return self.q.shape[0]

    @cached_property
    def columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cos, sin, shift) transposed, (J, N), (J, N), (3, N): the compiled kernels' pose-contiguous layout, made once."""
        return tuple(np.ascontiguousarray(a.T) for a in (self.cos, self.sin, self.shift))


def prepare_poses(robot: Robot, q: np.ndarray, targets_mm: np.ndarray | None = None) -> PoseSet:
    """targets_mm: (N, 3) per-row target offsets in DH frame J, mm (default: the robot's tool for every row)."""
    q = np.ascontiguousarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != robot.n_joints:
        raise ValueError(f"q must be (N, {robot.n_joints}), got {q.shape}")
    signed = q * robot.signs
    shift = np.zeros((len(q), 3)) if targets_mm is None else np.ascontiguousarray(targets_mm, dtype=float) - robot.tool
    if shift.shape != (len(q), 3):
        raise ValueError(f"targets_mm must be ({len(q)}, 3), got {shift.shape}")
    return PoseSet(q, np.cos(signed), np.sin(signed), shift)


def _batch(errors) -> tuple[np.ndarray, bool]:
    errors = np.asarray(errors, dtype=float)
    single = errors.ndim == 1
    return np.ascontiguousarray(np.atleast_2d(errors)), single


def _tool_batch(tool, robot: Robot, p: int) -> np.ndarray:
    tool = robot.tool if tool is None else np.asarray(tool, dtype=float)
    return np.ascontiguousarray(np.broadcast_to(tool, (p, 3)))


def _tool_rows(tool, robot: Robot, p: int) -> np.ndarray:
    """The kernels' tool argument: (1, 3) when every parameter vector shares it, else (P, 3), mm."""
    tool = robot.tool if tool is None else np.asarray(tool, dtype=float)
    return tool.reshape(1, 3) if tool.ndim == 1 else _tool_batch(tool, robot, p)


def _as_poses(robot: Robot, q_or_poses) -> PoseSet:
    return q_or_poses if isinstance(q_or_poses, PoseSet) else prepare_poses(robot, q_or_poses)


def to_base(robot: Robot, points: np.ndarray) -> np.ndarray:
    """(..., 3) points in DH frame 0 -> the robot base frame, mm (unchanged without a [base])."""
    if not robot.has_base:
        return points
    return points @ robot.base[:3, :3].T + robot.base[:3, 3]


def from_base(robot: Robot, points: np.ndarray) -> np.ndarray:
    """(..., 3) points in the robot base frame -> DH frame 0, mm (inverse of ``to_base``)."""
    if not robot.has_base:
        return points
    return np.ascontiguousarray((np.asarray(points, dtype=float) - robot.base[:3, 3]) @ robot.base[:3, :3])


def positions(robot: Robot, errors, q_or_poses, tool=None) -> np.ndarray:
    """Target positions, mm.

    errors: (P, 4J) or (4J,); q_or_poses: (N, J) rad or a PoseSet; tool: (3,) or (P, 3) mm in the
    flange frame (default the robot's). Returns (P, N, 3), or (N, 3) for a single error vector.
    """
    errors, single = _batch(errors)
    poses = _as_poses(robot, q_or_poses)
    if robot.has_prismatic:
        out = to_base(robot, _sliding_walk(robot, errors, poses.q, _tool_batch(tool, robot, len(errors)), shift=poses.shift))
        return out[0] if single else out
    if robot.modified:
        out = walk_positions(robot, errors, poses.q, tool)
        return out[0] if single else out
    out = np.empty((errors.shape[0], poses.n, 3))
    parallel = _parallel(errors.shape[0], poses.n)
    args = (*_links(robot, errors, parallel), *poses.columns, _tool_rows(tool, robot, len(errors)), out)
    if parallel:
        dh_kernels.positions_kernel_parallel(*args, numba.get_num_threads())
    else:
        dh_kernels.positions_kernel(*args)
    out = to_base(robot, out)
    return out[0] if single else out


def distance_sum(robot: Robot, errors, poses: PoseSet, measured: np.ndarray, tool=None) -> np.ndarray:
    """Seed eq. (1): sum over poses of |predicted - measured|, mm. (P,) for (P, 4J) errors."""
    errors, single = _batch(errors)
    if robot.has_prismatic:
        out = np.linalg.norm(positions(robot, errors, poses, tool) - measured, axis=-1).sum(axis=-1)
        return out[0] if single else out
    if robot.modified:
        out = np.linalg.norm(walk_positions(robot, errors, poses.q, tool) - measured, axis=-1).sum(axis=-1)
        return out[0] if single else out
    return _fused(robot, errors, single, poses, measured, tool, False)


def squared_sum(robot: Robot, errors, poses: PoseSet, measured: np.ndarray, tool=None) -> np.ndarray:
    """Sum over poses of |predicted - measured|^2, mm^2 (the least-squares objective)."""
    errors, single = _batch(errors)
    if robot.has_prismatic:
        out = np.sum((positions(robot, errors, poses, tool) - measured) ** 2, axis=(-1, -2))
        return out[0] if single else out
    if robot.modified:
        out = np.sum((walk_positions(robot, errors, poses.q, tool) - measured) ** 2, axis=(-1, -2))
        return out[0] if single else out
    return _fused(robot, errors, single, poses, measured, tool, True)


def _fused(robot: Robot, errors: np.ndarray, single: bool, poses: PoseSet, measured, tool, squared: bool):
    """The compiled eq.-(1) (or squared) sum of a standard-DH revolute arm; measured (N, 3) in the base frame."""
    out = np.empty(errors.shape[0])
    measured = np.asarray(measured, dtype=float) if not robot.has_base else from_base(robot, measured)  # B^-1 once
    parallel = _parallel(errors.shape[0], poses.n)
    args = (*_links(robot, errors, parallel), *poses.columns, _tool_rows(tool, robot, len(errors)), np.ascontiguousarray(measured.T), squared, out)
    if parallel:
        dh_kernels.distance_kernel_parallel(*args, numba.get_num_threads())
    else:
        dh_kernels.distance_kernel(*args)
    return out[0] if single else out


def _links(robot: Robot, errors: np.ndarray, parallel: bool) -> tuple:
    """The kernels' (dh, errors, links, fill): link constants computed in the kernel when its trig is numpy's."""
    if dh_kernels.trig_in_kernel(parallel):
        return robot.dh, errors, np.empty((errors.shape[0], 6, robot.n_joints)), True
    return robot.dh, errors, dh_kernels.link_terms(robot.dh, errors), False


def walk_positions(robot: Robot, errors, q: np.ndarray, tool=None, beta=None) -> np.ndarray:
    """Target positions, mm: (K, N, 3) for errors (K, 4J) and q (N, J) or (K, N, J) rad.

    The same point walk as the compiled kernel, for either convention, with joint angles that
    may differ per parameter vector. ``beta`` (K, J) rad, standard DH only: Hayati's extra
    rotation about y_i at the end of each link, T_i = Rz Tz Tx Rx(alpha_i) Ry(beta_i).
    Standard DH runs compiled (``_walk_kernel``), modified DH in numpy.
    """
    errors = np.atleast_2d(np.asarray(errors, dtype=float))
    k, j = errors.shape[0], robot.n_joints
    dh = robot.dh[None, :, :] + errors.reshape(k, j, 4)
    q = np.asarray(q, dtype=float)
    q3 = q if q.ndim == 3 else q[None]
    tool = _tool_batch(tool, robot, k)
    if beta is not None and robot.modified:
        raise ValueError("Hayati's beta is defined for standard DH links only")
    if robot.has_prismatic:
        return to_base(robot, _sliding_walk(robot, errors, q3, tool, beta=beta))
    if not robot.modified:
        beta = np.zeros((k, j)) if beta is None else np.asarray(beta, dtype=float)
        out = np.empty((k, q3.shape[1], 3))
        a, alpha, theta, d = (np.ascontiguousarray(dh[:, :, c]) for c in range(4))
        _walk_kernel(a, np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta), d, theta, robot.signs, np.ascontiguousarray(q3), tool, out)
        return to_base(robot, out)
    theta = dh[:, None, :, 2] + robot.signs * q3  # (K, N, J)
    n = theta.shape[1]
    vx, vy, vz = (np.broadcast_to(tool[:, None, c], (k, n)) for c in range(3))
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(dh[:, :, 1])[:, None, :], np.sin(dh[:, :, 1])[:, None, :]  # (K, 1, J)
    a, d = dh[:, None, :, 0], dh[:, None, :, 3]
    for i in range(j - 1, -1, -1):  # Rx(alpha) Tx(a) Rz(theta) Tz(d)
        ux, uy, uz = ct[..., i] * vx - st[..., i] * vy, st[..., i] * vx + ct[..., i] * vy, vz + d[..., i]
        vx, vy, vz = ux + a[..., i], ca[..., i] * uy - sa[..., i] * uz, sa[..., i] * uy + ca[..., i] * uz
    return to_base(robot, np.stack(np.broadcast_arrays(vx, vy, vz), axis=-1))


def _sliding_walk(robot: Robot, errors: np.ndarray, q: np.ndarray, tool: np.ndarray, beta=None, shift=None) -> np.ndarray:
    """(K, N, 3) target positions in DH frame 0, mm, of a robot with prismatic joints (numpy).

    errors (K, 4J); q (N, J) or (K or 1, N, J): rad for revolute, mm for prismatic joints;
    tool (K, 3); beta (K, J) Hayati's rotation about y_i (standard DH only); shift (N, 3) per-row
    target shifts in DH frame J. Each link is the robot file's convention with the joint variable
    added to theta (revolute) or d (prismatic).
    """
    k, j = errors.shape[0], robot.n_joints
    dh = robot.dh[None, :, :] + errors.reshape(k, j, 4)
    q3 = q if q.ndim == 3 else q[None]
    signed = robot.signs * q3  # (Kq, N, J)
    slide = robot.prismatic
    theta = dh[:, None, :, 2] + np.where(slide, 0.0, signed)  # (K, N, J)
    d = dh[:, None, :, 3] + np.where(slide, signed, 0.0)
    n = theta.shape[1]
    start = tool[:, None, :] + (0.0 if shift is None else shift[None, :, :])
    vx, vy, vz = (np.broadcast_to(start[..., c], (k, n)) for c in range(3))
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(dh[:, :, 1])[:, None, :], np.sin(dh[:, :, 1])[:, None, :]  # (K, 1, J)
    a = dh[:, None, :, 0]
    if beta is not None:
        cb, sb = np.cos(beta)[:, None, :], np.sin(beta)[:, None, :]
    for i in range(j - 1, -1, -1):
        if robot.modified:  # Rx(alpha) Tx(a) Rz(theta) Tz(d)
            ux, uy, uz = ct[..., i] * vx - st[..., i] * vy, st[..., i] * vx + ct[..., i] * vy, vz + d[..., i]
            vx, vy, vz = ux + a[..., i], ca[..., i] * uy - sa[..., i] * uz, sa[..., i] * uy + ca[..., i] * uz
            continue
        if beta is not None:  # Ry(beta) acts first on the point
            vx, vz = cb[..., i] * vx + sb[..., i] * vz, -sb[..., i] * vx + cb[..., i] * vz
        ux, uy, uz = vx + a[..., i], ca[..., i] * vy - sa[..., i] * vz, sa[..., i] * vy + ca[..., i] * vz + d[..., i]
        vx, vy, vz = ct[..., i] * ux - st[..., i] * uy, st[..., i] * ux + ct[..., i] * uy, uz
    return np.stack(np.broadcast_arrays(vx, vy, vz), axis=-1)


@numba.njit(cache=True)
def _walk_kernel(a, ca, sa, cb, sb, d, theta0, signs, q, tool, out):
    """out[p, n] for link constants (P, J), joint variables q (P or 1, N, J): Rz Tz Tx Rx Ry per link."""
    for p in range(a.shape[0]):
        pq = p if q.shape[0] > 1 else 0
        for n in range(q.shape[1]):
            vx, vy, vz = tool[p, 0], tool[p, 1], tool[p, 2]
            for i in range(a.shape[1] - 1, -1, -1):
                vx, vz = cb[p, i] * vx + sb[p, i] * vz, -sb[p, i] * vx + cb[p, i] * vz
                ux = vx + a[p, i]
                uy = ca[p, i] * vy - sa[p, i] * vz
                uz = sa[p, i] * vy + ca[p, i] * vz + d[p, i]
                angle = theta0[p, i] + signs[i] * q[pq, n, i]
                c, s = np.cos(angle), np.sin(angle)
                vx = c * ux - s * uy
                vy = s * ux + c * uy
                vz = uz
            out[p, n, 0] = vx
            out[p, n, 1] = vy
            out[p, n, 2] = vz


def link_matrices(robot: Robot, dh: np.ndarray, theta: np.ndarray, d=None) -> np.ndarray:
    """(N, J, 4, 4) link transforms from a (J, 4) table (a, alpha, -, d) and DH angles theta (N, J).

    d: (N, J) per-pose offsets, mm (a robot with prismatic joints), default the table's.
    """
    n, j = theta.shape
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(dh[:, 1]), np.sin(dh[:, 1])
    a, d = dh[:, 0], (dh[:, 3] if d is None else d)
    t = np.zeros((n, j, 4, 4))
    if robot.modified:
        # Rx(alpha) Tx(a) Rz(theta) Tz(d), multiplied out
        t[..., 0, 0], t[..., 0, 1], t[..., 0, 3] = ct, -st, a
        t[..., 1, 0], t[..., 1, 1], t[..., 1, 2], t[..., 1, 3] = ca * st, ca * ct, -sa, -sa * d
        t[..., 2, 0], t[..., 2, 1], t[..., 2, 2], t[..., 2, 3] = sa * st, sa * ct, ca, ca * d
    else:
        # Rz(theta) Tz(d) Tx(a) Rx(alpha), multiplied out
        t[..., 0, 0], t[..., 0, 1], t[..., 0, 2], t[..., 0, 3] = ct, -st * ca, st * sa, a * ct
        t[..., 1, 0], t[..., 1, 1], t[..., 1, 2], t[..., 1, 3] = st, ct * ca, -ct * sa, a * st
        t[..., 2, 1], t[..., 2, 2], t[..., 2, 3] = sa, ca, d
    t[..., 3, 3] = 1.0
    return t


def dh_transforms(robot: Robot, errors: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, J, 4, 4) link transforms T_i(q) for one error vector (4J,), built as explicit products."""
    dh = robot.dh + np.asarray(errors, dtype=float).reshape(robot.n_joints, 4)
    if robot.has_prismatic:
        signed = robot.signs * np.asarray(q, dtype=float)
        theta = dh[:, 2] + np.where(robot.prismatic, 0.0, signed)
        return link_matrices(robot, dh, theta, dh[:, 3] + np.where(robot.prismatic, signed, 0.0))
    theta = dh[:, 2] + robot.signs * np.asarray(q, dtype=float)  # (N, J)
    return link_matrices(robot, dh, theta)


def frames(robot: Robot, errors: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, J+1, 4, 4) base-frame poses of DH frames 0..J (frame 0 is the robot's ``base``), mm."""
    links = dh_transforms(robot, errors, np.atleast_2d(q))
    out = np.empty((links.shape[0], robot.n_joints + 1, 4, 4))
    out[:, 0] = robot.base
    for i in range(robot.n_joints):
        out[:, i + 1] = out[:, i] @ links[:, i]
    return out


def joint_axes(robot: Robot, frames_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint axes in the base frame from ``frames`` (N, J+1, 4, 4): directions (N, J, 3), unit,
    pointing where q_i turns positively (s_i z), and a point on each axis (N, J, 3), mm.

    Standard DH turns joint i about z_{i-1} through o_{i-1}; modified DH about z_i through o_i.
    """
    sel = slice(1, None) if robot.modified else slice(None, -1)
    return frames_[:, sel, :3, 2] * robot.signs[:, None], frames_[:, sel, :3, 3]


def jacobian(robot: Robot, errors: np.ndarray, q_or_poses, tool=None, frames_: np.ndarray | None = None) -> np.ndarray:
    """(N, 3, 4J) derivative of each target position (mm) with respect to the error vector.

    q_or_poses: (N, J) rad, or a PoseSet (whose per-row target shifts then count).
    Column order per joint (da, dalpha, dtheta, dd). Geometric form, standard DH: dtheta_i and
    dd_i act about / along z_{i-1} at o_{i-1}; da_i and dalpha_i along / about x_i at o_i.
    Modified DH: dalpha_i and da_i about / along x_{i-1} at o_{i-1}; dtheta_i and dd_i about /
    along z_i at o_i. ``frames_``: ``frames(robot, errors, q)`` when the caller has them already.
    """
    tool = robot.tool if tool is None else np.asarray(tool, dtype=float)
    q, shift = (q_or_poses.q, q_or_poses.shift) if isinstance(q_or_poses, PoseSet) else (q_or_poses, None)
    f = frames(robot, errors, q) if frames_ is None else frames_
    flange_tool = tool if shift is None else tool + shift  # (3,) or (N, 3)
    target = np.einsum("nij,nj->ni", f[:, -1, :3, :3], np.broadcast_to(flange_tool, (len(f), 3))) + f[:, -1, :3, 3]  # (N, 3)
    z_prev, o_prev = f[:, :-1, :3, 2], f[:, :-1, :3, 3]  # (N, J, 3)
    x_cur, o_cur = f[:, 1:, :3, 0], f[:, 1:, :3, 3]
    jac = np.empty((f.shape[0], 3, robot.n_joints, 4))
    if robot.modified:
        x_prev, z_cur = f[:, :-1, :3, 0], f[:, 1:, :3, 2]
        jac[:, :, :, 0] = np.moveaxis(x_prev, 2, 1)
        jac[:, :, :, 1] = np.moveaxis(np.cross(x_prev, target[:, None, :] - o_prev), 2, 1)
        jac[:, :, :, 2] = np.moveaxis(np.cross(z_cur, target[:, None, :] - o_cur), 2, 1)
        jac[:, :, :, 3] = np.moveaxis(z_cur, 2, 1)
        return jac.reshape(f.shape[0], 3, 4 * robot.n_joints)
    jac[:, :, :, 0] = np.moveaxis(x_cur, 2, 1)
    jac[:, :, :, 1] = np.moveaxis(np.cross(x_cur, target[:, None, :] - o_cur), 2, 1)
    jac[:, :, :, 2] = np.moveaxis(np.cross(z_prev, target[:, None, :] - o_prev), 2, 1)
    jac[:, :, :, 3] = np.moveaxis(z_prev, 2, 1)
    return jac.reshape(f.shape[0], 3, 4 * robot.n_joints)


# ---------------------------------------------------------------- parallel kernels (both cores)
# models/dh_kernels.py: the parameter vectors split into one chunk per thread; bit-identical to
# the serial kernel (tests/test_parallel_kernels.py).

PARALLEL_MIN_PAIRS = 2000  # (parameter vector, pose) pairs below which a thread hand-off costs more than it saves


def _parallel(n_vectors: int, n_poses: int) -> bool:
    """Use the parallel kernels: a large enough batch, and more than one thread allowed (models/threads.py)."""
    if n_vectors < 2 or n_vectors * n_poses < PARALLEL_MIN_PAIRS:
        return False
    if not threads.use_parallel():
        return False
    wanted = min(threads.kernel_threads(), numba.config.NUMBA_NUM_THREADS)
    if wanted < 2:
        return False
    if numba.get_num_threads() != wanted:
        numba.set_num_threads(wanted)
    return True
