"""URDF of a calibrated arm (models/calibrated.py): the user's own file patched, or generated for a DH robot.

``export_urdf`` is what ``--export-urdf`` writes: for a URDF robot (``--robot FILE.urdf
--tip-link NAME``) the input file with the calibration applied (models/urdf_patch.py); for a
DH robot (a preset or robot TOML) the file generated here.

Every joint's link transform is split around its motion, L_i(q) = A_i · M_i(s_i q) · B_i
(standard DH: A_i = I, B_i = Rz(theta_off) Tz(d) Tx(a) Rx(alpha); modified DH: A_i = Rx(alpha)
Tx(a) Rz(theta_off), B_i = Tz(d); M_i = Rz(s_i q) for a revolute joint, Tz(s_i q) for a
prismatic one, since Rz and Tz commute), so the world's chain B E(b) prod_i [L_i(q_i) E(p_i)] F
tool (B the robot's nominal base, F its flange placement, models/robot.py) is

    world --fixed(B E(b) B^-1)--> base_link --joint_1(origin B A_1, axis s_1 z)--> link_1
          --joint_2(origin B_1 E(p_1) A_2)--> link_2 ... link_J --fixed(B_J E(p_J) F)--> tool0
          --fixed(F^-1 tool offset)--> calsim_tcp (the calibrated measured point, tool0 orientation)

exactly: ``base_link`` is the robot base frame as calibrated, the estimated base is the fixed
joint from ``world`` (the identity for an uncalibrated nominal arm), Hayati's beta and
joint-frames' placements sit in the joint origins, and ``tool0`` is the flange as ROS-Industrial
names it (the manufacturer's flange, ``[tool] flange_rotation``: z out of the flange; DH frame J
for a DH file without a flange placement). The measured point is its own link, so a tool
offset never moves ``tool0``. A prismatic joint's origin, axis and limits are in metres
(calsim's q in mm / 1000). Origins in metres, angles in rad, as ``repr`` of floats; roll / pitch
/ yaw are URDF's (R = Rz(yaw) Ry(pitch) Rx(roll)), computed by models/urdf_patch.py's ``rpy``.
A compliance or a lumped gravity sag is not expressible in URDF: both exports refuse them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .calibrated import CalibratedArm, arm_of_robot
from calsim.files.escapes import xml_attr
from calsim.files.exceptions import InputError
from .robot import Robot
from .transforms import placement
from .urdf_patch import TCP_JOINT, TCP_LINK, is_urdf_robot, patched_urdf, rpy

MM = 1e-3  # metres per millimetre (URDF lengths are metres)
# URDF requires effort and velocity limits; a kinematic model knows neither. Placeholders of the
# right order for a 10 kg-class arm (documented in docs/workflow.md), never 0 (which planners read as "cannot move").
VELOCITY_RAD_S = 3.0
EFFORT_NM = 1000.0
VELOCITY_M_S = 0.5  # a prismatic joint's placeholders (m/s, N)
EFFORT_N = 1000.0
LINK_RADIUS_M = (0.075, 0.065, 0.06, 0.05, 0.045, 0.035, 0.03)  # as models/mjcf.py


def _split_link(robot: Robot, row: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) 4x4, mm: the parts of link ``row`` (a, alpha, theta_off, d) before and after its motion (Rz or Tz)."""
    a, alpha, theta, d = row
    rz = placement([0, 0, 0, 0, 0, theta])
    tz, tx, rx = placement([0, 0, d, 0, 0, 0]), placement([a, 0, 0, 0, 0, 0]), placement([0, 0, 0, alpha, 0, 0])
    if robot.modified:
        return rx @ tx @ rz, tz
    return np.eye(4), rz @ tz @ tx @ rx


def _origin(t: np.ndarray) -> str:
    xyz = t[:3, 3] * MM
    angles = rpy(t[:3, :3])
    return f'<origin xyz="{" ".join(repr(float(v)) for v in xyz)}" rpy="{" ".join(repr(float(v)) for v in angles)}"/>'


def _visual(radius: float, rgba: str) -> list[str]:
    return [
        "    <visual>",
        f'      <geometry><cylinder radius="{radius!r}" length="{2.5 * radius!r}"/></geometry>',
        f'      <material name="calsim_orange"><color rgba="{rgba}"/></material>',
        "    </visual>",
    ]


def _link(name: str, radius: float | None = None) -> list[str]:
    if radius is None:
        return [f"  <link name={xml_attr(name)}/>"]
    return [f"  <link name={xml_attr(name)}>", *_visual(radius, "0.95 0.45 0.1 1"), "  </link>"]


def _fixed(name: str, parent: str, child: str, t: np.ndarray) -> list[str]:
    return [
        f'  <joint name={xml_attr(name)} type="fixed">',
        f"    <parent link={xml_attr(parent)}/>",
        f"    <child link={xml_attr(child)}/>",
        f"    {_origin(t)}",
        "  </joint>",
    ]


def check_expressible(arm: CalibratedArm) -> None:
    """InputError (one line) for a term URDF cannot hold: a compliance, a lumped gravity sag."""
    if arm.has_compliance:
        raise InputError(f"URDF cannot express the joint compliance of model {arm.model!r}; export it with --export-mjcf (joint stiffness) or calibrated.toml")
    if arm.has_lumped_gravity:
        raise InputError(f"URDF cannot express the lumped gravity sag of model {arm.model!r}; it is in calibrated.toml")
    if arm.has_harmonics or arm.has_thermal:
        raise InputError(f"URDF cannot express the joint harmonic or thermal terms of model {arm.model!r}; they are in calibrated.toml")


def export_urdf(arm: CalibratedArm) -> str:
    """What ``--export-urdf`` writes: the user's URDF patched (a URDF robot), else ``arm_urdf``."""
    return patched_urdf(arm) if is_urdf_robot(arm) else arm_urdf(arm)


def arm_urdf(arm: CalibratedArm, *, name: str | None = None) -> str:
    """The calibrated arm as a generated URDF (module docstring); joint limits are the nominal robot's ranges."""
    check_expressible(arm)
    robot = arm.nominal
    dh = robot.dh + arm.dh_errors
    radii = [LINK_RADIUS_M[min(i, len(LINK_RADIUS_M) - 1)] for i in range(robot.n_joints + 1)]
    lines = ['<?xml version="1.0"?>', f"<robot name={xml_attr(name or arm.name)}>", *_link("world"), *_link("base_link", radii[0])]
    base = placement(arm.base)
    first = np.eye(4)  # what precedes A_1 inside base_link
    if robot.has_base:  # base_link is the robot base frame: B E(b) = (B E(b) B^-1) B
        base, first = robot.base @ base @ np.linalg.inv(robot.base), np.array(robot.base)
    lines += _fixed("world_to_base", "world", "base_link", base)
    parent, after = "base_link", first  # after: B_{i-1} E(p_{i-1}), what follows the previous motion
    for i, joint in enumerate(robot.joints):
        before, behind = _split_link(robot, dh[i])
        child = f"link_{i + 1}"
        slide = joint.kind == "prismatic"
        scale = 1000.0 if slide else 1.0  # limits: rad, or m for a slide (divided: 350 mm is 0.35 m, not 0.35000000000000003)
        effort, velocity = (EFFORT_N, VELOCITY_M_S) if slide else (EFFORT_NM, VELOCITY_RAD_S)
        lines += _link(child, radii[i])
        lines += [
            f'  <joint name={xml_attr(joint.name or f"joint_{i + 1}")} type="{"prismatic" if slide else "revolute"}">',
            f"    <parent link={xml_attr(parent)}/>",
            f"    <child link={xml_attr(child)}/>",
            f"    {_origin(after @ before)}",
            f'    <axis xyz="0 0 {joint.sign}"/>',
            f'    <limit lower="{joint.min_rad / scale!r}" upper="{joint.max_rad / scale!r}" effort="{effort!r}" velocity="{velocity!r}"/>',
            "  </joint>",
        ]
        parent, after = child, behind @ placement(arm.placements[i])
    tool = np.eye(4)  # the measured point, oriented as tool0
    tool[:3, 3] = robot.tool  # in DH frame J
    if robot.flange_rotation is not None or robot.flange_translation_mm is not None:  # flange = the manufacturer's frame F
        after, tool[:3, 3] = after @ robot.flange, np.linalg.solve(robot.flange, np.append(robot.tool, 1.0))[:3]
    lines += _link("tool0") + _fixed("tool0_fixed", parent, "tool0", after)  # the flange: DH frame J · E(p_J) · F
    lines += _link(TCP_LINK) + _fixed(TCP_JOINT, "tool0", TCP_LINK, tool)  # the calibrated measured point
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def urdf_text(robot: Robot, error_table=None, *, name: str | None = None) -> str:
    """A robot file's arm (its [calibration] terms included) as URDF, error_table (J, 4) added to its DH table."""
    arm = arm_of_robot(robot)
    if error_table is not None:
        table = np.asarray(error_table, dtype=float)
        if table.shape != (robot.n_joints, 4):
            raise InputError(f"error table must be {robot.n_joints} rows of 4 numbers for robot {robot.name}")
        arm = replace(arm, dh_errors=arm.dh_errors + table)
    return arm_urdf(arm, name=name or robot.name)


__all__ = ["EFFORT_N", "EFFORT_NM", "VELOCITY_M_S", "VELOCITY_RAD_S", "arm_urdf", "check_expressible", "export_urdf", "urdf_text", "xml_attr"]
