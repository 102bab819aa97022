"""The ranges a robot may hold, whatever file it came from (a robot TOML, models/robot.py, or a URDF
chain, models/urdf_chain.py): lengths within MAX_LENGTH_MM (100 m), angles within MAX_ANGLE_DEG (ten
turns), link masses within MAX_MASS_KG, at most MAX_JOINTS moving joints, and a target that can move.
Numbers beyond them describe no robot and overflow the kinematics or the calibration later, so they
are refused when the robot is read (docs/design.md: bad input is one line, before any work).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from calsim.files.exceptions import InputError
from .robot_frames import MAX_LENGTH_MM

if TYPE_CHECKING:
    from .robot import Robot

MAX_ANGLE_DEG = 3600.0  # ten turns: beyond this an angle is a typo
MAX_MASS_KG = 100_000.0  # 100 t: beyond this a link mass is a typo (and overflows the compliance model)
MAX_JOINTS = 64  # moving joints in one chain: arms have 6-8, humanoid chains under 20; 4J parameters per fit
MIN_REACH_MM = 1.0  # links, slides and tool offset adding up to less than this: the target never leaves one point


def reach_bound_mm(robot: Robot) -> float:
    """An upper bound on the target's distance from DH frame 0's origin, mm: every a, d, slide travel
    and the tool offset laid end to end (the arm reaches no farther, whatever its joint values)."""
    travel = sum(abs(j.a_mm) + abs(j.d_mm) + (max(abs(j.min_rad), abs(j.max_rad)) if j.kind == "prismatic" else 0.0) for j in robot.joints)
    return float(travel + np.linalg.norm(robot.tool))


def check_reach(robot: Robot, source: str) -> None:
    """InputError for a robot whose target cannot move: its a, d, slide travel and tool offset add up
    to under MIN_REACH_MM, so every axis passes through one point (data would later look like a unit slip)."""
    reach = reach_bound_mm(robot)
    if reach < MIN_REACH_MM:
        raise InputError(
            f"{source}: robot {robot.name!r} has no length: its a_mm, d_mm, slide ranges and tool offset add up to "
            f"{reach:.3g} mm, so its target never leaves one point; check the robot's lengths"
        )


def check_robot_ranges(robot: Robot, source: str) -> None:
    """InputError unless every number of ``robot`` lies in the ranges a robot TOML may hold (``parse_robot``):
    lengths within MAX_LENGTH_MM, angles within MAX_ANGLE_DEG, masses within MAX_MASS_KG, at most MAX_JOINTS joints.
    For robots made otherwise (a URDF chain, models/urdf_chain.py), so that any robot can be written as a TOML and read back."""
    if robot.n_joints > MAX_JOINTS:
        raise InputError(f"{source}: {robot.n_joints} moving joints; calsim models chains of at most {MAX_JOINTS}")
    for i, (name, j) in enumerate(zip(robot.joint_names, robot.joints)):
        slide = j.kind == "prismatic"
        values = [("a_mm", j.a_mm, MAX_LENGTH_MM), ("d_mm", j.d_mm, MAX_LENGTH_MM),
                  ("alpha_deg", math.degrees(j.alpha_rad), MAX_ANGLE_DEG), ("theta_offset_deg", math.degrees(j.theta_offset_rad), MAX_ANGLE_DEG),
                  ("min_mm" if slide else "min_deg", j.min_rad if slide else math.degrees(j.min_rad), MAX_LENGTH_MM if slide else MAX_ANGLE_DEG),
                  ("max_mm" if slide else "max_deg", j.max_rad if slide else math.degrees(j.max_rad), MAX_LENGTH_MM if slide else MAX_ANGLE_DEG)]
        values += [("com_mm", float(np.max(np.abs(j.com_mm))), MAX_LENGTH_MM)] if j.com_mm is not None else []
        values += [("mass_kg", j.mass_kg, MAX_MASS_KG)] if j.mass_kg is not None else []
        for key, value, bound in values:
            if not (math.isfinite(value) and abs(value) <= bound):
                raise InputError(f"{source}: joint {i + 1} ({name}): {key} = {value:.6g} is beyond {bound:g}, more than a robot file may hold")
    frames = [("the base translation", robot.base[:3, 3]), ("the flange translation", robot.flange[:3, 3]), ("the tool offset", robot.tool)]
    for what, vector in frames:
        if not np.all(np.abs(vector) <= MAX_LENGTH_MM):
            raise InputError(f"{source}: {what} {np.round(vector, 3).tolist()} mm is beyond {MAX_LENGTH_MM:g} mm, more than a robot file may hold")
