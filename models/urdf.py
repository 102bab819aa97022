"""URDF text of a DH arm (nominal, or with an error table folded in) for ROS users.

Link ``link_i`` is DH frame i-1 turned by joint i: joint i has no origin offset of its own
beyond the previous link's static transform, so the chain is

    base_link --joint_1(axis s_1 z)--> link_1 --joint_2(origin = S_1, axis s_2 z)--> link_2 ...
    link_J --fixed(origin = S_J)--> flange (DH frame J) --fixed(tool offset)--> target

with ``S_i = Rz(theta_off_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, the DH link transform at q = 0. Since
``Rz(theta_off + s q) Tz(d) Tx(a) Rx(alpha) = Rz(s q) S``, the URDF chain at joint angles q is
the DH chain exactly. Origins are written in metres, angles in rad, as ``repr`` of floats.
S has no pitch (it is Rz Rx), so its URDF roll/pitch/yaw are exact.
"""

from __future__ import annotations

import math

import numpy as np

from .escapes import xml_attr
from .exceptions import InputError
from .robot import Robot
from .transforms import rotation_angles

MM = 1e-3  # metres per millimetre (URDF lengths are metres)


def _static_link(a_mm: float, alpha: float, theta: float, d_mm: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(xyz m, rpy rad) of Rz(theta) Tz(d) Tx(a) Rx(alpha): translation (a cos, a sin, d), rpy (alpha, 0, theta)."""
    xyz = (a_mm * math.cos(theta) * MM, a_mm * math.sin(theta) * MM, d_mm * MM)
    return xyz, (alpha, 0.0, theta)


def _origin(xyz, rpy) -> str:
    return f'<origin xyz="{" ".join(repr(float(v)) for v in xyz)}" rpy="{" ".join(repr(float(v)) for v in rpy)}"/>'


def urdf_text(robot: Robot, error_table=None, *, name: str | None = None) -> str:
    """The arm as URDF; error_table (J, 4) in docs/design.md order is added to the nominal table.

    Joint limits are the robot's ranges (rad); effort and velocity, which URDF requires and a
    kinematic model does not know, are written as 0.
    """
    table = np.zeros((robot.n_joints, 4)) if error_table is None else np.asarray(error_table, dtype=float)
    if table.shape != (robot.n_joints, 4):
        raise InputError(f"error table must be {robot.n_joints} rows of 4 numbers for robot {robot.name}")
    dh = robot.dh + table
    lines = ['<?xml version="1.0"?>', f"<robot name={xml_attr(name or robot.name)}>", '  <link name="base_link"/>']
    parent, origin = "base_link", ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    if robot.has_base:  # DH frame 0 in the robot base frame (docs/design.md): joint 1's origin
        origin = (tuple(robot.base[:3, 3] * MM), tuple(rotation_angles(robot.base[:3, :3])))
    for i, joint in enumerate(robot.joints):
        child = f"link_{i + 1}"
        slide = joint.kind == "prismatic"  # Rz Tz(d + s q) = Tz(s q) Rz Tz(d): a slide along z before S_i
        scale = MM if slide else 1.0
        lines += [
            f'  <link name="{child}"/>',
            f'  <joint name="joint_{i + 1}" type="{"prismatic" if slide else "revolute"}">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f"    {_origin(*origin)}",
            f'    <axis xyz="0 0 {joint.sign}"/>',
            f'    <limit lower="{joint.min_rad * scale!r}" upper="{joint.max_rad * scale!r}" effort="0" velocity="0"/>',
            "  </joint>",
        ]
        parent, origin = child, _static_link(dh[i, 0], dh[i, 1], dh[i, 2], dh[i, 3])
    lines += [
        '  <link name="flange"/>',  # DH frame J
        '  <joint name="flange_fixed" type="fixed">',
        f'    <parent link="{parent}"/>',
        '    <child link="flange"/>',
        f"    {_origin(*origin)}",
        "  </joint>",
        '  <link name="target"/>',  # the measured point (SMR), in DH frame J
        '  <joint name="target_fixed" type="fixed">',
        '    <parent link="flange"/>',
        '    <child link="target"/>',
        f"    {_origin(robot.tool * MM, (0.0, 0.0, 0.0))}",
        "  </joint>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"
