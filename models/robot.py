"""Robot descriptions: the DH table of an arm, its joint ranges and its measured target.

A robot is read from a TOML file (schema in docs/design.md). Joint variables ``q`` are what the
controller reports (for the KUKA preset, the axis angles A1..A6); the DH angle of joint i is
``theta_i = theta_offset_i + sign_i * q_i``.

``convention`` (top level, optional): ``"standard"`` (default) reads each [[joint]] row as the
standard DH link T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i); ``"modified"`` (Craig) reads it as
T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i), i.e. a row's ``a_mm`` / ``alpha_deg`` are
those of the link before the joint. Optional per-joint ``mass_kg`` and ``com_mm`` (centre of mass
of the link moved by the joint, in its DH frame i) describe the mass model (models/masses.py).
Unknown keys anywhere are an error.
"""

from __future__ import annotations

import math
from functools import cached_property
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .documents import parse_toml, read_bounded_text
from .escapes import toml_string
from .exceptions import InputError
from .limits import MAX_LENGTH_MM  # noqa: F401  (part of this module's interface)

DEFAULT_ROBOT = "kr10-paper"
PRESET_DIR = Path(__file__).parent / "presets"
_JOINT_KEYS = ("a_mm", "alpha_deg", "d_mm", "theta_offset_deg", "min_deg", "max_deg")
_OPTIONAL_JOINT_KEYS = ("sign", "mass_kg", "com_mm")
_TOP_KEYS = ("name", "joint", "tool", "convention")
CONVENTIONS = ("standard", "modified")
MAX_ANGLE_DEG = 3600.0  # ten turns: beyond this an angle is a typo
MAX_MASS_KG = 100_000.0  # 100 t: beyond this a link mass is a typo (and overflows the compliance model)


@dataclass(frozen=True)
class Joint:
    a_mm: float  # common-normal length
    alpha_rad: float  # twist about x_i
    d_mm: float  # offset along z_{i-1}
    theta_offset_rad: float  # DH angle at q = 0
    min_rad: float  # joint range, in the joint variable's convention
    max_rad: float
    sign: int = 1  # theta = theta_offset + sign * q
    mass_kg: float | None = None  # mass of the link this joint moves (models/masses.py); None: unknown
    com_mm: tuple[float, float, float] | None = None  # its centre of mass in DH frame i; None: the default
    kind: str = "revolute"  # "revolute" (q turns theta, rad) or "prismatic" (q slides d, mm)
    name: str = ""  # the joint's own name (a URDF joint name), "" when the file gives none


@dataclass(frozen=True)
class Robot:
    name: str
    joints: tuple[Joint, ...]
    tool_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)  # target in the flange (DH frame J)
    source: str = field(default="", compare=False)  # preset name or file path it came from
    flange_rotation: tuple[tuple[float, ...], ...] | None = None  # R: p_dh = R p_flange (manufacturer's flange frame), or None
    convention: str = "standard"  # "standard" or "modified" (Craig) DH, see the module docstring

    @property
    def modified(self) -> bool:
        return self.convention == "modified"

    @property
    def has_masses(self) -> bool:
        return all(j.mass_kg is not None for j in self.joints)

    @cached_property
    def prismatic(self) -> np.ndarray:
        """(J,) bool: True where the joint variable is a length (mm) sliding d, not an angle."""
        return _frozen(np.array([j.kind == "prismatic" for j in self.joints], dtype=bool))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """(J,) the joints' own names, ``q1``, ``q2``, ... where the file gives none."""
        return tuple(j.name or f"q{i + 1}" for i, j in enumerate(self.joints))

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def n_params(self) -> int:
        return 4 * len(self.joints)

    @cached_property
    def dh(self) -> np.ndarray:
        """(J, 4) nominal DH table in error-table column order: a mm, alpha rad, theta_offset rad, d mm."""
        return _frozen(np.array([[j.a_mm, j.alpha_rad, j.theta_offset_rad, j.d_mm] for j in self.joints]))

    @cached_property
    def signs(self) -> np.ndarray:
        """(J,) +1 or -1: direction of each joint variable about its DH z axis."""
        return _frozen(np.array([j.sign for j in self.joints], dtype=float))

    @cached_property
    def limits(self) -> np.ndarray:
        """(J, 2) joint ranges, rad, [min, max] per joint."""
        return _frozen(np.array([[j.min_rad, j.max_rad] for j in self.joints]))

    @cached_property
    def tool(self) -> np.ndarray:
        """(3,) target position in the flange frame, mm."""
        return _frozen(np.array(self.tool_offset_mm, dtype=float))

    def with_tool(self, offset_mm, frame: str = "dh") -> Robot:
        """The robot with the target at ``offset_mm`` (3,) mm, given in ``frame`` ("dh" or "flange")."""
        if not (isinstance(offset_mm, (list, tuple, np.ndarray)) and len(offset_mm) == 3 and all(_is_number(v) for v in offset_mm)):
            raise InputError(f"tool offset must be three finite numbers in mm, got {offset_mm!r}")
        offset = self.tool_in_dh(np.array(offset_mm, dtype=float), frame)
        return replace(self, tool_offset_mm=tuple(float(v) for v in offset))

    def tool_in_dh(self, offset_mm: np.ndarray, frame: str) -> np.ndarray:
        """(3,) a target offset given in ``frame`` expressed in DH frame J, mm."""
        if frame not in TOOL_FRAMES:
            raise InputError(f"unknown tool frame {frame!r}; choose from {', '.join(TOOL_FRAMES)}")
        if frame == "dh":
            return offset_mm
        if self.flange_rotation is None:
            raise InputError(f"robot {self.name} has no [tool] flange_rotation, so a target cannot be given in its flange frame")
        return np.array(self.flange_rotation) @ offset_mm

    def to_toml(self) -> str:
        """The robot file (docs/design.md schema); numbers as ``repr(float)``, so they read back exactly."""
        lines = [f"name = {toml_string(self.name)}"] + ([f'convention = "{self.convention}"'] if self.modified else []) + [""]
        for j in self.joints:
            extra = ([f"mass_kg = {_num(j.mass_kg)}"] if j.mass_kg is not None else []) + (
                [f"com_mm = [{', '.join(_num(v) for v in j.com_mm)}]"] if j.com_mm is not None else []
            )
            lines += [
                "[[joint]]",
                f"a_mm = {_num(j.a_mm)}",
                f"alpha_deg = {_num(math.degrees(j.alpha_rad))}",
                f"d_mm = {_num(j.d_mm)}",
                f"theta_offset_deg = {_num(math.degrees(j.theta_offset_rad))}",
                f"sign = {int(j.sign)}",
                f"min_deg = {_num(math.degrees(j.min_rad))}",
                f"max_deg = {_num(math.degrees(j.max_rad))}",
                *extra,
                "",
            ]
        lines += ["[tool]", 'frame = "dh"', f"offset_mm = [{', '.join(_num(v) for v in self.tool_offset_mm)}]"]
        if self.flange_rotation is not None:
            rows = ", ".join("[" + ", ".join(_num(v) for v in row) + "]" for row in self.flange_rotation)
            lines.append(f"flange_rotation = [{rows}]")
        lines.append("")
        return "\n".join(lines)


def _num(value) -> str:
    """A TOML float: numpy scalars would print as ``np.float64(...)``."""
    return repr(float(value))


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_robot(name_or_path: str | Path = DEFAULT_ROBOT) -> Robot:
    """A preset by name (``kr10-paper``, ``kr10r1420``) or any robot TOML file by path."""
    text_name = str(name_or_path)
    if text_name in preset_names():
        text = (PRESET_DIR / f"{text_name}.toml").read_text()
        return parse_robot(text, source=text_name)
    path = Path(text_name)
    if not path.is_file():
        raise InputError(
            f"unknown robot {text_name!r}: not a preset ({', '.join(preset_names())}) and no such file"
        )
    return parse_robot(read_bounded_text(path, "robot file"), source=str(path))  # size-checked before reading


def parse_robot(text: str, source: str = "<string>") -> Robot:
    doc = parse_toml(text, source)  # any parse or structure problem is one InputError (models/documents.py)
    unknown = set(doc) - set(_TOP_KEYS)
    if unknown:
        raise InputError(f"{source}: unknown key(s) {', '.join(sorted(unknown))}; a robot file has {', '.join(_TOP_KEYS)}")
    convention = doc.get("convention", "standard")
    if convention not in CONVENTIONS:
        raise InputError(f"{source}: convention must be one of {', '.join(CONVENTIONS)}, got {convention!r}")
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(f"{source}: missing 'name' (a non-empty string)")
    rows = doc.get("joint")
    if not isinstance(rows, list) or len(rows) < 2 or not all(isinstance(r, dict) for r in rows):
        raise InputError(f"{source}: needs at least two [[joint]] tables")
    joints = tuple(_parse_joint(row, i + 1, source) for i, row in enumerate(rows))
    with_mass = [j.mass_kg is not None for j in joints]
    if any(with_mass) and not all(with_mass):
        raise InputError(f"{source}: mass_kg is given for some joints only; give it for every joint or none")
    tool_table = doc.get("tool", {})
    if not isinstance(tool_table, dict):
        raise InputError(f"{source}: [tool] must be a table with offset_mm = [x, y, z]")
    tool = tool_table.get("offset_mm", [0.0, 0.0, 0.0])
    if not (isinstance(tool, list) and len(tool) == 3 and all(_is_number(v) for v in tool)):
        raise InputError(f"{source}: [tool] offset_mm must be a list of three numbers")
    if any(abs(v) > MAX_LENGTH_MM for v in tool):
        raise InputError(f"{source}: [tool] offset_mm {tool} is beyond {MAX_LENGTH_MM:g} mm")
    robot = Robot(name, joints, (0.0, 0.0, 0.0), source, flange_rotation=_parse_flange_rotation(tool_table, source), convention=convention)
    frame = _tool_frame(tool_table, source)  # its messages name the source already
    try:
        return robot.with_tool(tool, frame)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None


# ---- the target's frame: [tool] frame / flange_rotation -------------------------------------
# A target offset is measured in DH frame J unless [tool] frame = "flange": then it is in the
# manufacturer's flange frame (KUKA $TOOL, ROS tool0), which the file relates to DH frame J by
# flange_rotation R (rows; p_dh = R p_flange).
TOOL_FRAMES = ("dh", "flange")
_TOOL_KEYS = ("offset_mm", "frame", "flange_rotation")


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


def _frozen(array: np.ndarray) -> np.ndarray:
    """Read-only: the robot's arrays are computed once (cached_property) and shared by every caller."""
    array.setflags(write=False)
    return array


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


def _parse_joint(row: dict, index: int, source: str) -> Joint:
    where = f"{source}: joint {index}"
    for key in _JOINT_KEYS:
        if key not in row:
            raise InputError(f"{where}: missing field '{key}'")
        if not _is_number(row[key]):
            raise InputError(f"{where}: '{key}' must be a finite number, got {row[key]!r}")
    for key in _JOINT_KEYS:
        bound = MAX_LENGTH_MM if key.endswith("_mm") else MAX_ANGLE_DEG
        if abs(row[key]) > bound:
            raise InputError(f"{where}: '{key}' = {row[key]!r} is beyond {bound:g} {'mm' if key.endswith('_mm') else 'deg'}")
    unknown = set(row) - set(_JOINT_KEYS) - set(_OPTIONAL_JOINT_KEYS)
    if unknown:
        raise InputError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
    sign = row.get("sign", 1)
    if sign not in (1, -1) or isinstance(sign, bool):
        raise InputError(f"{where}: 'sign' must be 1 or -1, got {sign!r}")
    mass = row.get("mass_kg")
    if mass is not None and not (_is_number(mass) and 0 <= mass <= MAX_MASS_KG):
        raise InputError(f"{where}: 'mass_kg' must be a number in [0, {MAX_MASS_KG:g}] kg, got {mass!r}")
    com = row.get("com_mm")
    if com is not None:
        if mass is None:
            raise InputError(f"{where}: 'com_mm' needs 'mass_kg'")
        if not (isinstance(com, list) and len(com) == 3 and all(_is_number(v) for v in com)):
            raise InputError(f"{where}: 'com_mm' must be a list of three numbers (mm, DH frame {index})")
        if any(abs(v) > MAX_LENGTH_MM for v in com):
            raise InputError(f"{where}: 'com_mm' {com} is beyond {MAX_LENGTH_MM:g} mm")
    if row["min_deg"] >= row["max_deg"]:
        raise InputError(f"{where}: min_deg {row['min_deg']} is not below max_deg {row['max_deg']}")
    return Joint(
        a_mm=float(row["a_mm"]),
        alpha_rad=math.radians(row["alpha_deg"]),
        d_mm=float(row["d_mm"]),
        theta_offset_rad=math.radians(row["theta_offset_deg"]),
        min_rad=math.radians(row["min_deg"]),
        max_rad=math.radians(row["max_deg"]),
        sign=int(sign),
        mass_kg=None if mass is None else float(mass),
        com_mm=None if com is None else tuple(float(v) for v in com),
    )
