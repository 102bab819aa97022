"""MuJoCo model of a DH arm, built in memory with MjSpec.

One body per DH frame. Body i sits at T_i(q=0) in its parent; its hinge passes through the
parent's origin o_{i-1} along s_i z_{i-1}, so turning it by q gives
Rz(theta_off + s_i q) Tz(d) Tx(a) Rx(alpha) exactly. Lengths are converted from mm to metres
here and nowhere else in the model.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .robot import Robot

MM = 1e-3  # metres per millimetre
TARGET_SITE = "target"
LINK_RADIUS_M = (0.075, 0.065, 0.06, 0.05, 0.045, 0.035, 0.03)  # by joint index; last reused


def link_name(i: int) -> str:
    return f"link{i}"


def rotation_to_quat(rot: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot).reshape(-1))
    return quat  # wxyz


def _link_static_transform(a, alpha, theta, d) -> np.ndarray:
    """4x4 DH transform of one link at q = 0, lengths in metres."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def build_spec(robot: Robot, error_table: np.ndarray | None = None) -> mujoco.MjSpec:
    """MjSpec of the arm with DH table nominal + error_table ((J, 4), Table-2 order), on a floor."""
    dh = robot.dh + (0.0 if error_table is None else np.asarray(error_table, dtype=float).reshape(-1, 4))
    spec = mujoco.MjSpec()
    spec.modelname = robot.name
    spec.compiler.degree = False
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.1], rgba=[0.8, 0.8, 0.8, 1]
    )
    parent = spec.worldbody
    lengths = np.abs(dh[:, 0]) + np.abs(dh[:, 3])
    radii = [LINK_RADIUS_M[min(i, len(LINK_RADIUS_M) - 1)] for i in range(robot.n_joints)]
    for i, joint in enumerate(robot.joints):
        a, alpha, theta, d = dh[i, 0] * MM, dh[i, 1], dh[i, 2], dh[i, 3] * MM
        t0 = _link_static_transform(a, alpha, theta, d)
        rot, pos = t0[:3, :3], t0[:3, 3]
        body = parent.add_body(name=link_name(i + 1), pos=pos, quat=rotation_to_quat(rot))
        joint_pos = -rot.T @ pos  # o_{i-1} in this body's frame
        z_prev = rot.T @ np.array([0.0, 0.0, 1.0])
        body.add_joint(
            name=f"q{i + 1}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            pos=joint_pos,
            axis=joint.sign * z_prev,
            range=[joint.min_rad, joint.max_rad],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        )
        # the link drawn as capsules o_{i-1} -> o_{i-1} + d z_{i-1} -> o_i
        corner = joint_pos + d * z_prev
        for start, end in ((joint_pos, corner), (corner, np.zeros(3))):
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
    spec.add_exclude(bodyname1="world", bodyname2=link_name(1))
    n = len(lengths)
    for i in range(n):
        for j in range(i + 2, n):
            gap = lengths[i + 1 : j].sum() * MM
            if gap < radii[i] + radii[j]:
                spec.add_exclude(bodyname1=link_name(i + 1), bodyname2=link_name(j + 1))


def build_model(robot: Robot, error_table: np.ndarray | None = None) -> mujoco.MjModel:
    return build_spec(robot, error_table).compile()
