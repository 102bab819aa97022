"""The rigid frames of a robot file: ``[base]`` (DH frame 0 in the robot base frame) and the
flange of ``[tool]`` (``flange_rotation`` + ``flange_translation_mm``: the manufacturer's flange, or
a URDF chain's tip link, in DH frame J). Schema in docs/design.md; parsed into rows that
models/robot.py keeps on the Robot.
"""

from __future__ import annotations

import math

import numpy as np

from calsim.files.exceptions import InputError
from .transforms import placement

MAX_LENGTH_MM = 100_000.0  # lengths and offsets beyond 100 m describe no robot (and overflow the kinematics)
_BASE_KEYS = ("translation_mm", "rotation", "placement")


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


# ---- the target's frame: [tool] frame / flange_rotation -------------------------------------
# A target offset is measured in DH frame J unless [tool] frame = "flange": then it is in the
# manufacturer's flange frame (KUKA $TOOL, ROS tool0), which the file relates to DH frame J by
# flange_rotation R (rows) and flange_translation_mm t: p_dh = R p_flange + t.
TOOL_FRAMES = ("dh", "flange")
_TOOL_KEYS = ("offset_mm", "frame", "flange_rotation", "flange_translation_mm")


def _three(value) -> bool:
    return isinstance(value, list) and len(value) == 3 and all(_is_number(v) for v in value)


def _rotation_rows(rows, what: str, source: str) -> np.ndarray:
    ok = isinstance(rows, list) and len(rows) == 3 and all(_three(r) for r in rows)
    rot = np.array(rows, dtype=float) if ok else None
    if rot is None or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
        raise InputError(f"{source}: {what} must be a 3x3 rotation matrix (orthonormal rows, determinant +1)")
    return rot


def _parse_base(table, source: str):
    """[base] as (3, 4) rows [R | t mm], or None (DH frame 0 is the robot base frame)."""
    if table is None:
        return None
    if not isinstance(table, dict) or set(table) - set(_BASE_KEYS):
        raise InputError(f"{source}: [base] must be a table with translation_mm and rotation, or placement (keys {', '.join(_BASE_KEYS)})")
    if "placement" in table:
        if set(table) != {"placement"}:
            raise InputError(f"{source}: [base] takes placement or translation_mm + rotation, not both")
        p = table["placement"]
        if not (isinstance(p, list) and len(p) == 6 and all(_is_number(v) for v in p)):
            raise InputError(f"{source}: [base] placement must be six numbers [x, y, z mm, rx, ry, rz deg]")
        m = placement(np.array(p[:3] + [math.radians(v) for v in p[3:]], dtype=float))
        rot, shift = m[:3, :3], m[:3, 3]
    else:
        shift = table.get("translation_mm", [0.0, 0.0, 0.0])
        if not _three(shift):
            raise InputError(f"{source}: [base] translation_mm must be a list of three numbers")
        rot = _rotation_rows(table.get("rotation", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "[base] rotation", source)
    if any(abs(v) > MAX_LENGTH_MM for v in shift):
        raise InputError(f"{source}: [base] translation {list(shift)} is beyond {MAX_LENGTH_MM:g} mm")
    return tuple(tuple(float(v) for v in list(r) + [t]) for r, t in zip(rot, shift))


def _parse_flange_translation(table: dict, source: str):
    shift = table.get("flange_translation_mm")
    if shift is None:
        return None
    if not _three(shift) or any(abs(v) > MAX_LENGTH_MM for v in shift):
        raise InputError(f"{source}: [tool] flange_translation_mm must be three numbers within {MAX_LENGTH_MM:g} mm")
    if table.get("flange_rotation") is None:
        raise InputError(f"{source}: [tool] flange_translation_mm needs flange_rotation")
    return tuple(float(v) for v in shift)


def _tool_frame(table: dict, source: str) -> str:
    unknown = set(table) - set(_TOOL_KEYS)
    if unknown:
        raise InputError(f"{source}: unknown key(s) in [tool]: {', '.join(sorted(unknown))}; [tool] has {', '.join(_TOOL_KEYS)}")
    frame = table.get("frame", "dh")
    if frame not in TOOL_FRAMES:
        raise InputError(f"{source}: [tool] frame must be one of {', '.join(TOOL_FRAMES)}, got {frame!r}")
    return frame


def _parse_flange_rotation(table: dict, source: str):
    """The 3x3 rotation as a tuple of rows, or None; it must be a proper rotation (to 1e-9)."""
    rows = table.get("flange_rotation")
    if rows is None:
        return None
    ok = isinstance(rows, list) and len(rows) == 3 and all(isinstance(r, list) and len(r) == 3 and all(_is_number(v) for v in r) for r in rows)
    rot = np.array(rows, dtype=float) if ok else None
    if rot is None or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9) or np.linalg.det(rot) < 0:
        raise InputError(f"{source}: [tool] flange_rotation must be a 3x3 rotation matrix (orthonormal rows, determinant +1)")
    return tuple(tuple(float(v) for v in r) for r in rows)
