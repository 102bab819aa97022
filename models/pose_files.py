"""Joint-angle CSV files: a pose set without measurements.

Header ``q1_deg,...,qN_deg``, one row per pose, joint variables in degrees (what the controller
takes), values written with ``repr`` so reading gives back exactly what was written. Reading
also accepts a measurement CSV (``...,x_mm,y_mm,z_mm``) and ignores its positions, so a pose set
can be taken from an earlier campaign.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calsim.files import outputs

from calsim.models.csv_numbers import shorten
from calsim.models.dataset import read_number_table
from calsim.files.exceptions import InputError

POSITION_COLUMNS = ["x_mm", "y_mm", "z_mm"]
PLAN_COLUMNS = ["predicted_mm"]  # a plan's predicted held-out error after each pose (calsim plan); empty while undefined


def pose_header(n_joints: int, joint_units=None) -> list[str]:
    """q1_deg..qN_deg; ``qi_mm`` where ``joint_units[i]`` is "mm" (a prismatic joint's travel)."""
    units = joint_units or ("deg",) * n_joints
    return [f"q{i + 1}_{units[i]}" for i in range(n_joints)]


def pose_csv_text(q_deg: np.ndarray, joint_units=None) -> str:
    q_deg = np.atleast_2d(np.asarray(q_deg, dtype=float))
    lines = [",".join(pose_header(q_deg.shape[1], joint_units))]
    lines += [",".join(repr(float(v)) for v in row) for row in q_deg]
    return "\n".join(lines) + "\n"


def write_poses(path: Path, q_deg: np.ndarray, joint_units=None) -> None:
    """Write (N, J) joint angles, degrees (mm for "mm" joints); the file appears complete or not at all."""
    outputs.check_target(Path(path))
    outputs.write_files({Path(path): pose_csv_text(q_deg, joint_units)})


def _pose_and_number_columns(names: list[str]) -> list[int]:
    """Every column but a plan's predicted_mm, which is empty where the prediction is undefined."""
    return [i for i, h in enumerate(names) if h not in PLAN_COLUMNS]


def read_poses(path: Path, n_joints: int | None = None, joint_units=None) -> np.ndarray:
    """(N, J) joint angles in degrees (mm for prismatic joints) from a joint-angle or measurement CSV.

    ``joint_units``: the robot's ("deg" / "mm" per joint); the file's q columns must say the same.
    Bad content is an InputError."""
    names, values = read_number_table(path, "pose file", select=_pose_and_number_columns)
    names = names[: -len(PLAN_COLUMNS)] if names[-len(PLAN_COLUMNS):] == PLAN_COLUMNS else names  # a plan: its last column is not read

    joints = sum(1 for h in names if h.startswith("q"))
    units = tuple(joint_units) if joint_units is not None and len(joint_units) == joints else None
    expected = pose_header(joints, units)
    if joints < 1 or names not in (expected, expected + POSITION_COLUMNS):
        raise InputError(f"{path}: header must be {','.join(expected) if joints else 'q1_deg..qN_deg'} (optionally followed by x_mm,y_mm,z_mm), got {shorten(','.join(names), 240)}")
    if n_joints is not None and joints != n_joints:
        raise InputError(f"{path}: has {joints} joint columns, the robot has {n_joints} joints")
    return values[:, :joints]
