"""The calibrated robot: the nominal DH table with the identified errors folded in.

A calibration reports errors (result.json ``error_table``, docs/design.md order and units); the
calibrated arm is the robot whose DH table is nominal + errors, so its plain forward kinematics
(errors zero) are the calibration's predictions. Written as a robot TOML any ``--robot`` option
loads; parameters the data could not identify keep the value the result reports for them (zero
for least squares) and are named in the file's header.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .escapes import toml_comment
from .exceptions import InputError
from .robot import Joint, Robot


def calibrated_robot(nominal: Robot, error_table, tool_offset_mm=None) -> Robot:
    """nominal + error_table ((J, 4): da mm, dalpha rad, dtheta rad, dd mm) as a Robot.

    tool_offset_mm: (3,) the target in DH frame J when the calibration estimated it (default
    the nominal robot's). Joint ranges and signs are the nominal ones.
    """
    table = np.asarray(error_table, dtype=float)
    if table.shape != (nominal.n_joints, 4) or not np.all(np.isfinite(table)):
        raise InputError(f"error table must be {nominal.n_joints} rows of 4 finite numbers for robot {nominal.name}, got shape {table.shape}")
    dh = nominal.dh + table
    joints = tuple(
        Joint(
            a_mm=float(row[0]), alpha_rad=float(row[1]), theta_offset_rad=float(row[2]), d_mm=float(row[3]),
            min_rad=j.min_rad, max_rad=j.max_rad, sign=j.sign, kind=j.kind, name=j.name,
        )
        for j, row in zip(nominal.joints, dh)
    )
    robot = replace(nominal, name=f"{nominal.name}-calibrated", joints=joints)
    return robot if tool_offset_mm is None else robot.with_tool(tool_offset_mm)


def calibrated_toml(nominal: Robot, error_table, *, not_identified=(), tool_offset_mm=None, notes=()) -> str:
    """The calibrated robot file, with a header saying where it came from and what it does not hold."""
    robot = calibrated_robot(nominal, error_table, tool_offset_mm)
    header = [
        f"# Calibrated {toml_comment(nominal.name)}: nominal DH table ({toml_comment(nominal.source or nominal.name)}) + identified errors.",
        "# Load it with --robot FILE; its forward kinematics are the calibration's predictions.",
    ]
    if not_identified:
        header.append("# Not identifiable from the data, held at the value the result reports: " + toml_comment(", ".join(not_identified)))
    header += [f"# {toml_comment(line)}" for line in notes]  # names are the user's text: escaped (models/escapes.py)
    return "\n".join(header) + "\n" + robot.to_toml()
