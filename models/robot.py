"""Robot descriptions: the DH table of an arm, its joint ranges and its measured target.

A robot is read from a TOML file (schema in docs/design.md). Joint variables ``q`` are what the
controller reports (for the KUKA preset, the axis angles A1..A6); the DH angle of joint i is
``theta_i = theta_offset_i + sign_i * q_i``.

``convention`` (top level, optional): ``"standard"`` (default) reads each [[joint]] row as the
standard DH link T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i); ``"modified"`` (Craig) reads it as
T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i), i.e. a row's ``a_mm`` / ``alpha_deg`` are
those of the link before the joint. Optional per-joint ``mass_kg`` and ``com_mm`` (centre of mass
of the link moved by the joint, in its DH frame i) describe the mass model (models/masses.py).
A joint with ``type = "prismatic"`` slides: its variable q (mm) moves d, d_i = d_offset + s_i q,
and its range is ``min_mm`` / ``max_mm``; ``name`` gives a joint its own name. ``[base]`` places
DH frame 0 in the robot base frame (default the identity; a URDF chain's base link, see
models/urdf_chain.py): ``translation_mm`` + ``rotation`` (rows), or ``placement = [x, y, z mm,
rx, ry, rz deg]`` (docs/design.md convention).
A calibrated robot file (``calibrated.toml``) may add a ``[calibration]`` table: the terms a DH
table cannot hold (estimated base, per-frame placements, compliance); models/calibrated.py reads
and documents it, ``Robot.calibration`` keeps it. Unknown keys anywhere are an error.
"""

from __future__ import annotations

import math
import os
from functools import cached_property
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from calsim.files.documents import parse_toml, read_bounded_text
from calsim.files.escapes import toml_string
from calsim.files.exceptions import InputError
from .robot_frames import MAX_LENGTH_MM, TOOL_FRAMES, _is_number, _parse_base, _parse_flange_rotation, _parse_flange_translation, _tool_frame
from .robot_ranges import MAX_ANGLE_DEG, MAX_JOINTS, MAX_MASS_KG, check_reach, check_robot_ranges  # noqa: F401  (re-exported)
from .urdf_checks import check_urdf_path
from .robot_refs import URDF_SUFFIX, robot_file, robot_ref, split_robot_ref  # noqa: F401  (re-exported)

DEFAULT_ROBOT = "kr10-paper"
PRESET_DIR = Path(__file__).parent / "presets"
_JOINT_KEYS = ("a_mm", "alpha_deg", "d_mm", "theta_offset_deg", "min_deg", "max_deg")
_OPTIONAL_JOINT_KEYS = ("sign", "mass_kg", "com_mm", "type", "name")
_PRISMATIC_KEYS = ("a_mm", "alpha_deg", "d_mm", "theta_offset_deg", "min_mm", "max_mm")
JOINT_TYPES = ("revolute", "prismatic")
_TOP_KEYS = ("name", "joint", "tool", "convention", "base", "calibration")
CONVENTIONS = ("standard", "modified")


@dataclass(frozen=True)
class Joint:
    a_mm: float  # common-normal length
    alpha_rad: float  # twist about x_i
    d_mm: float  # offset along z_{i-1}
    theta_offset_rad: float  # DH angle at q = 0
    min_rad: float  # joint range, in the joint variable's convention (rad; mm for a prismatic joint)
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
    flange_rotation: tuple[tuple[float, ...], ...] | None = None  # R: p_dh = R p_flange + t (manufacturer's flange frame), or None
    convention: str = "standard"  # "standard" or "modified" (Craig) DH, see the module docstring
    base_frame: tuple[tuple[float, ...], ...] | None = None  # (3, 4) rows [R | t mm]: DH frame 0 in the robot base frame; None: identity
    flange_translation_mm: tuple[float, float, float] | None = None  # t of the flange placement (with flange_rotation); None: zero
    calibration: dict | None = field(default=None, compare=False, repr=False)  # a calibrated file's [calibration] terms (models/calibrated.py)
    links: tuple[str, str] = field(default=("", ""), compare=False)  # (base link, tip link) of a URDF chain, else ("", "")

    @property
    def has_base(self) -> bool:
        """True when DH frame 0 is not the robot base frame (models/kinematics.py applies ``base``)."""
        return self.base_frame is not None

    @cached_property
    def base(self) -> np.ndarray:
        """(4, 4) DH frame 0 in the robot base frame, mm (the identity unless [base] says otherwise)."""
        out = np.eye(4)
        if self.base_frame is not None:
            out[:3] = np.array(self.base_frame, dtype=float)
        return _frozen(out)

    @cached_property
    def flange(self) -> np.ndarray:
        """(4, 4) the flange (a URDF chain's tip link) in DH frame J, mm: p_dh = R p_flange + t."""
        out = np.eye(4)
        if self.flange_rotation is not None:
            out[:3, :3] = np.array(self.flange_rotation, dtype=float)
        if self.flange_translation_mm is not None:
            out[:3, 3] = self.flange_translation_mm
        return _frozen(out)

    @property
    def has_prismatic(self) -> bool:
        return any(j.kind == "prismatic" for j in self.joints)

    def q_from_file(self, q_file) -> np.ndarray:
        """(..., J) joint variables as files hold them (deg; mm for prismatic joints) -> rad / mm."""
        q_file = np.asarray(q_file, dtype=float)
        return np.where(self.prismatic, q_file, np.radians(q_file)) if self.has_prismatic else np.radians(q_file)

    def q_to_file(self, q) -> np.ndarray:
        """(..., J) joint variables rad / mm -> file units (deg; mm for prismatic joints)."""
        q = np.asarray(q, dtype=float)
        return np.where(self.prismatic, q, np.degrees(q)) if self.has_prismatic else np.degrees(q)

    @property
    def joint_units(self) -> tuple[str, ...]:
        """(J,) unit of each joint variable in files: "deg" (revolute) or "mm" (prismatic)."""
        return tuple("mm" if j.kind == "prismatic" else "deg" for j in self.joints)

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
        """(J, 2) joint ranges, [min, max] per joint: rad, mm for prismatic joints."""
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
        out = np.array(self.flange_rotation) @ offset_mm
        return out if self.flange_translation_mm is None else out + np.array(self.flange_translation_mm)

    def to_toml(self) -> str:
        """The robot file (docs/design.md schema); numbers as ``repr(float)``, so they read back exactly."""
        lines = [f"name = {toml_string(self.name)}"] + ([f'convention = "{self.convention}"'] if self.modified else []) + [""]
        if self.base_frame is not None:
            rows = ", ".join("[" + ", ".join(_num(v) for v in row[:3]) + "]" for row in self.base_frame)
            lines += ["[base]", f"translation_mm = [{', '.join(_num(row[3]) for row in self.base_frame)}]", f"rotation = [{rows}]", ""]
        for j in self.joints:
            extra = ([f"mass_kg = {_num(j.mass_kg)}"] if j.mass_kg is not None else []) + (
                [f"com_mm = [{', '.join(_num(v) for v in j.com_mm)}]"] if j.com_mm is not None else []
            )
            prismatic = j.kind == "prismatic"
            scale = (lambda v: v) if prismatic else math.degrees
            unit = "mm" if prismatic else "deg"
            lines += [
                "[[joint]]",
                *([f"name = {toml_string(j.name)}"] if j.name else []),
                *(['type = "prismatic"'] if prismatic else []),
                f"a_mm = {_num(j.a_mm)}",
                f"alpha_deg = {_num(math.degrees(j.alpha_rad))}",
                f"d_mm = {_num(j.d_mm)}",
                f"theta_offset_deg = {_num(math.degrees(j.theta_offset_rad))}",
                f"sign = {int(j.sign)}",
                f"min_{unit} = {_num(scale(j.min_rad))}",
                f"max_{unit} = {_num(scale(j.max_rad))}",
                *extra,
                "",
            ]
        lines += ["[tool]", 'frame = "dh"', f"offset_mm = [{', '.join(_num(v) for v in self.tool_offset_mm)}]"]
        if self.flange_rotation is not None:
            rows = ", ".join("[" + ", ".join(_num(v) for v in row) + "]" for row in self.flange_rotation)
            lines.append(f"flange_rotation = [{rows}]")
        if self.flange_translation_mm is not None:
            lines.append(f"flange_translation_mm = [{', '.join(_num(v) for v in self.flange_translation_mm)}]")
        lines.append("")
        return "\n".join(lines)


def _num(value) -> str:
    """A TOML float: numpy scalars would print as ``np.float64(...)``."""
    return repr(float(value))


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_robot(name_or_path: str | Path = DEFAULT_ROBOT, *, tip_link: str | None = None, base_link: str | None = None) -> Robot:
    """A preset by name (``kr10-paper``, ``kr10r1420``), any robot TOML file by path, or a URDF file
    (``*.urdf``, or a reference ``FILE.urdf#tip=NAME[,base=NAME]``) with the measured chain from
    ``base_link`` (default its root) to ``tip_link`` (models/urdf_chain.py). Link names with a
    TOML robot are an InputError."""
    text_name = robot_ref(str(name_or_path), tip_link, base_link)
    path, tip, base = split_robot_ref(text_name)
    if path.lower().endswith(URDF_SUFFIX):
        from .urdf_chain import load_urdf_robot  # here: only URDF robots pay for the XML parser

        return load_urdf_robot(path, tip_link=tip, base_link=base)
    if tip_link or base_link:
        raise InputError(f"--tip-link / --base-link choose the chain of a URDF robot (FILE.urdf); {text_name} is a DH robot")
    if text_name in preset_names():
        text = (PRESET_DIR / f"{text_name}.toml").read_text()
        return parse_robot(text, source=text_name)
    path = Path(text_name)
    if os.path.lexists(path):  # a folder, device or FIFO is named as such, never opened (models/urdf_checks.py)
        check_urdf_path(path, "robot file")
    if not path.is_file():
        raise InputError(
            f"unknown robot {text_name!r}: not a preset ({', '.join(preset_names())}) and no such file"
        )
    return parse_robot(read_bounded_text(path, "robot file"), source=str(path))  # size-checked before reading


def parse_robot(text: str, source: str = "<string>") -> Robot:
    doc = parse_toml(text, source)  # any parse or structure problem is one InputError (files/documents.py)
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
    if len(rows) > MAX_JOINTS:
        raise InputError(f"{source}: {len(rows)} [[joint]] tables; calsim models chains of at most {MAX_JOINTS} moving joints")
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
    robot = Robot(
        name, joints, (0.0, 0.0, 0.0), source, flange_rotation=_parse_flange_rotation(tool_table, source), convention=convention,
        base_frame=_parse_base(doc.get("base"), source), flange_translation_mm=_parse_flange_translation(tool_table, source),
    )
    frame = _tool_frame(tool_table, source)  # its messages name the source already
    try:
        robot = robot.with_tool(tool, frame)
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    check_reach(robot, source)
    if "calibration" in doc:  # a calibrated robot's extra terms (models/calibrated.py); imported here: it imports this module
        from .calibrated import parse_block

        robot = replace(robot, calibration=parse_block(doc["calibration"], robot, source))
    return robot


def _frozen(array: np.ndarray) -> np.ndarray:
    """Read-only: the robot's arrays are computed once (cached_property) and shared by every caller."""
    array.setflags(write=False)
    return array


def _parse_joint(row: dict, index: int, source: str) -> Joint:
    where = f"{source}: joint {index}"
    kind = row.get("type", "revolute")
    if kind not in JOINT_TYPES:
        raise InputError(f"{where}: 'type' must be one of {', '.join(JOINT_TYPES)}, got {kind!r}")
    name = row.get("name", "")
    if not isinstance(name, str):
        raise InputError(f"{where}: 'name' must be a string, got {name!r}")
    if kind == "prismatic":
        return _parse_prismatic(row, where, name)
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
        name=name,
    )


def _parse_prismatic(row: dict, where: str, name: str) -> Joint:
    """A sliding joint: q (mm) moves d; its range is min_mm / max_mm (no min_deg / max_deg)."""
    angular_range = [k for k in ("min_deg", "max_deg") if k in row]
    if angular_range:
        raise InputError(f"{where}: a prismatic joint's range is min_mm / max_mm (mm of travel), not {', '.join(angular_range)}")
    as_revolute = {**{k: v for k, v in row.items() if k not in ("min_mm", "max_mm", "type", "name")}, "min_deg": 0.0, "max_deg": 1.0}
    for key in ("min_mm", "max_mm"):
        if key not in row:
            raise InputError(f"{where}: missing field '{key}'")
        if not _is_number(row[key]) or abs(row[key]) > MAX_LENGTH_MM:
            raise InputError(f"{where}: '{key}' must be a finite number within {MAX_LENGTH_MM:g} mm, got {row[key]!r}")
    if row["min_mm"] >= row["max_mm"]:
        raise InputError(f"{where}: min_mm {row['min_mm']} is not below max_mm {row['max_mm']}")
    joint = _parse_joint(as_revolute, int(where.rsplit(" ", 1)[-1]), where.rsplit(": joint", 1)[0])
    return replace(joint, min_rad=float(row["min_mm"]), max_rad=float(row["max_mm"]), kind="prismatic", name=name)
