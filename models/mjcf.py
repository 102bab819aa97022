"""MuJoCo model of the actual arm (a ``World``), built in memory with MjSpec.

One body per actual DH frame: ``base`` is frame 0 at B · E(b) in the world (B the robot's nominal
base, ``Robot.base``), body i sits at
DH_i(q=0) · E(p_i) in its parent (docs/world.md); its hinge passes through the parent's origin
o_{i-1} along s_i z_{i-1} (standard DH; for a modified-DH robot file, through the origin of
Rx(alpha_{i-1}) Tx(a_{i-1}) along its z), so turning it by q gives DH_i(q) · E(p_i) exactly,
tilted axes included. A prismatic joint is a slide joint along the same axis (Rz and Tz commute,
so sliding d by q is a translation along z_{i-1}); its qpos is in metres, ``qpos`` converts.
Lengths are converted from mm to metres here and nowhere else in the model.
"""

from __future__ import annotations

import mujoco
import numpy as np

from calsim.files.escapes import xml_chars
from .robot import Robot
from .transforms import placement
from .world import World, as_world

MM = 1e-3  # metres per millimetre
TARGET_SITE = "target"
BASE_BODY = "base"  # DH frame 0: the mounting of axis 1
TRACKER_BODY = "tracker"
LINK_RADIUS_M = (0.075, 0.065, 0.06, 0.05, 0.045, 0.035, 0.03)  # by joint index; last reused


def link_name(i: int) -> str:
    return f"link{i}"


def rotation_to_quat(rot: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).reshape(-1))
    return quat  # wxyz


def _link_static_transform(a, alpha, theta, d) -> np.ndarray:
    """4x4 standard DH transform of one link at q = 0, lengths in metres."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _before_joint(a, alpha, modified: bool) -> np.ndarray:
    """4x4 part of a link transform that comes before its joint's rotation, metres.

    Standard DH turns first (identity); modified (Craig) DH, Rx(alpha) Tx(a) Rz(theta) Tz(d),
    moves along the previous link first, so its joint axis is z of Rx(alpha) Tx(a).
    """
    if not modified:
        return np.eye(4)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0, a], [0.0, ca, -sa, 0.0], [0.0, sa, ca, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _link_at_zero(a, alpha, theta, d, modified: bool) -> np.ndarray:
    """4x4 link transform at q = 0 in the robot file's convention, metres."""
    if not modified:
        return _link_static_transform(a, alpha, theta, d)
    ct, st = np.cos(theta), np.sin(theta)
    turn = np.array([[ct, -st, 0.0, 0.0], [st, ct, 0.0, 0.0], [0.0, 0.0, 1.0, d], [0.0, 0.0, 0.0, 1.0]])
    return _before_joint(a, alpha, True) @ turn


def qpos(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(..., J) MuJoCo joint positions for joint variables q: rad as they are, prismatic mm -> m."""
    q = np.asarray(q, dtype=float)
    return np.where(robot.prismatic, q * MM, q) if robot.has_prismatic else q


def joint_range(robot: Robot, joint) -> list[float]:
    """[min, max] of one joint in MuJoCo units (rad, or metres for a slide)."""
    scale = MM if joint.kind == "prismatic" else 1.0
    return [joint.min_rad * scale, joint.max_rad * scale]


def _placement_m(p: np.ndarray) -> np.ndarray:
    """4x4 placement E(p) of (x, y, z mm, rx, ry, rz rad), translation in metres."""
    return placement(np.concatenate([np.asarray(p[:3], float) * MM, p[3:]]))


def _base_m(robot: Robot) -> np.ndarray:
    """4x4 nominal base B with its translation in metres."""
    out = np.array(robot.base)
    out[:3, 3] *= MM
    return out


def build_spec(actual: Robot | World, error_table: np.ndarray | None = None) -> mujoco.MjSpec:
    """MjSpec of the actual arm on a floor.

    actual: a World, or a nominal Robot with an optional error table ((J, 4), Table-2 order) for
    the DH-only world nominal + error_table.
    """
    world = as_world(actual, error_table)
    robot = world.robot
    dh = robot.dh + world.dh_errors
    spec = mujoco.MjSpec()
    spec.modelname = xml_chars(robot.name)  # MuJoCo escapes <, &, " itself, not control characters
    spec.compiler.degree = False
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.1], rgba=[0.8, 0.8, 0.8, 1]
    )
    base = _placement_m(world.base)
    if robot.has_base:  # only then: a product with the identity would turn -0.0 into +0.0 and change the quaternion's bits
        base = _base_m(robot) @ base
    parent = spec.worldbody.add_body(name=BASE_BODY, pos=base[:3, 3], quat=rotation_to_quat(base[:3, :3]))
    lengths = np.abs(dh[:, 0]) + np.abs(dh[:, 3])
    radii = [LINK_RADIUS_M[min(i, len(LINK_RADIUS_M) - 1)] for i in range(robot.n_joints)]
    for i, joint in enumerate(robot.joints):
        a, alpha, theta, d = dh[i, 0] * MM, dh[i, 1], dh[i, 2], dh[i, 3] * MM
        t0 = _link_at_zero(a, alpha, theta, d, robot.modified) @ _placement_m(world.placements[i])
        rot, pos = t0[:3, :3], t0[:3, 3]
        body = parent.add_body(name=link_name(i + 1), pos=pos, quat=rotation_to_quat(rot))
        pivot = _before_joint(a, alpha, robot.modified)  # the joint axis: its z through its origin
        parent_origin = -rot.T @ pos  # o_{i-1} in this body's frame
        joint_pos = rot.T @ (pivot[:3, 3] - pos)  # a point of the axis (o_{i-1} for standard DH)
        z_prev = rot.T @ pivot[:3, 2]
        body.add_joint(
            name=f"q{i + 1}",
            type=mujoco.mjtJoint.mjJNT_SLIDE if joint.kind == "prismatic" else mujoco.mjtJoint.mjJNT_HINGE,
            pos=joint_pos,
            axis=joint.sign * z_prev,
            range=joint_range(robot, joint),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
        # the link drawn as capsules o_{i-1} (-> the axis point, modified DH) -> + d along the axis -> o_i
        corner = joint_pos + d * z_prev
        for start, end in ((parent_origin, joint_pos), (joint_pos, corner), (corner, np.zeros(3))):
            if np.linalg.norm(end - start) > 1e-3:
                body.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                    fromto=np.concatenate([start, end]),
                    size=[radii[i], 0, 0],
                    rgba=[0.95, 0.45, 0.1, 1],
                )
        # Placeholder mass properties (kinematics ignores them; sag studies set real ones).
        body.explicitinertial = True
        body.mass = 2.0 + 25.0 * (abs(a) + abs(d))
        body.ipos = 0.5 * joint_pos
        body.inertia = [0.05, 0.05, 0.05]
        parent = body
    parent.add_site(name=TARGET_SITE, pos=robot.tool * MM, size=[0.01, 0, 0], rgba=[0, 0.6, 1, 1])
    _exclude_touching_links(spec, lengths, radii)
    return spec


def _exclude_touching_links(spec: mujoco.MjSpec, lengths: np.ndarray, radii: list[float]) -> None:
    """Exclude contacts that exist by construction, so any contact left is a real collision.

    The first link stands on the floor; links joined through a chain of (nearly) zero-length links
    — a spherical wrist, the 20 mm elbow offset — share a joint region and always touch.
    """
    spec.add_exclude(bodyname1="world", bodyname2=link_name(1))  # the floor is in the world body
    n = len(lengths)
    for i in range(n):
        for j in range(i + 2, n):
            gap = lengths[i + 1 : j].sum() * MM
            if gap < radii[i] + radii[j]:
                spec.add_exclude(bodyname1=link_name(i + 1), bodyname2=link_name(j + 1))


def add_tracker(spec: mujoco.MjSpec, position_mm, rotation: np.ndarray) -> None:
    """The laser tracker's body at ``position_mm`` (3,) with ``rotation`` (3, 3) in the base frame.

    Its box is visual only (no contacts), so it never changes what the arm measures.
    """
    body = spec.worldbody.add_body(name=TRACKER_BODY, pos=np.asarray(position_mm, float) * MM, quat=rotation_to_quat(rotation))
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.1, 0.15], contype=0, conaffinity=0, rgba=[0.2, 0.2, 0.25, 1])


def build_model(actual: Robot | World, error_table: np.ndarray | None = None) -> mujoco.MjModel:
    return build_spec(actual, error_table).compile()
