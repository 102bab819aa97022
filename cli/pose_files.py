"""Joint-angle CSV files: a pose set without measurements.

Header ``q1_deg,...,qN_deg``, one row per pose, joint variables in degrees (what the controller
takes), values written with ``repr`` so reading gives back exactly what was written. Reading
also accepts a measurement CSV (``...,x_mm,y_mm,z_mm``) and ignores its positions, so a pose set
can be taken from an earlier campaign.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from calsim.models.dataset import atomic_write_texts, check_writable
from calsim.models.exceptions import InputError

POSITION_COLUMNS = ["x_mm", "y_mm", "z_mm"]


def pose_header(n_joints: int) -> list[str]:
    return [f"q{i + 1}_deg" for i in range(n_joints)]


def pose_csv_text(q_deg: np.ndarray) -> str:
    q_deg = np.atleast_2d(np.asarray(q_deg, dtype=float))
    lines = [",".join(pose_header(q_deg.shape[1]))]
    lines += [",".join(repr(float(v)) for v in row) for row in q_deg]
    return "\n".join(lines) + "\n"


def write_poses(path: Path, q_deg: np.ndarray) -> None:
    """Write (N, J) joint angles, degrees; the file appears complete or not at all."""
    check_writable(Path(path))
    atomic_write_texts({Path(path): pose_csv_text(q_deg)})


def read_poses(path: Path, n_joints: int | None = None) -> np.ndarray:
    """(N, J) joint angles in degrees from a joint-angle or measurement CSV. Bad content is an InputError."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such pose file: {path}")
    try:
        with path.open(newline="") as fh:
            rows = [row for row in csv.reader(fh) if row]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None
    if not rows:
        raise InputError(f"{path}: empty file")
    names = [h.strip() for h in rows[0]]
    joints = sum(1 for h in names if h.startswith("q"))
    if joints < 1 or names not in (pose_header(joints), pose_header(joints) + POSITION_COLUMNS):
        raise InputError(f"{path}: header must be q1_deg..qN_deg (optionally followed by x_mm,y_mm,z_mm), got {','.join(names)}")
    if n_joints is not None and joints != n_joints:
        raise InputError(f"{path}: has {joints} joint columns, the robot has {n_joints} joints")
    if len(rows) < 2:
        raise InputError(f"{path}: no poses")
    out = np.empty((len(rows) - 1, joints))
    for r, row in enumerate(rows[1:]):
        if len(row) != len(names):
            raise InputError(f"{path}: line {r + 2} has {len(row)} fields, expected {len(names)}")
        for c in range(joints):
            try:
                value = float(row[c])
            except ValueError:
                raise InputError(f"{path}: line {r + 2}, column {names[c]}: not a number ({row[c]!r})") from None
            if not math.isfinite(value):
                raise InputError(f"{path}: line {r + 2}, column {names[c]}: {row[c].strip()} is not a finite number")
            out[r, c] = value
    return out
