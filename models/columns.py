"""Named-column measurement files: which columns of a CSV are the joints, the points and a sigma.

A measurement file is a table under one header line; its columns are found by name, never by
position (docs/workflow.md, "Bringing your own measurements"):

- joints: ``Columns.joints`` (``--joint-columns a,b,...``) if given, else calsim's own names
  ``q1_deg..qJ_deg`` (``q{i}_mm`` for a prismatic joint i), else the robot's joint names
  (``Robot.joint_names``, for a chain whose joints are named, e.g. a URDF's);
- points: ``Columns.points`` (``--point-columns x1,y1,z1[;x2,y2,z2;...]``) if given, else
  ``x_mm,y_mm,z_mm``, else ``x1_mm,y1_mm,z1_mm,x2_mm,...`` (several targets per pose, one group
  of three per target, pose-major rows in memory as for ``--targets`` data);
- units: ``units`` (mm or m) for the points, the prismatic joints and a sigma column whose name
  does not end in ``_mm`` / ``_m``; ``angle_units`` (deg or rad) for the revolute joints. The
  Dataset holds degrees and millimetres whatever the file's units;
- ``sigma``: one extra column carried as a per-row measurement sigma, mm (not used by the fit).

Matching is case-insensitive. Every other column is ignored and named in ``ColumnMap.ignored``
(the command line prints it once). Lines starting with ``#`` are comments; the delimiter
(``,``, ``;`` or tab) is taken from the header line. Missing, duplicated and non-numeric named
columns are one-line InputErrors naming the columns that exist.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, Iterator

import numpy as np

from calsim.files.exceptions import InputError

from .csv_numbers import shorten

if TYPE_CHECKING:
    from .orientation_columns import OrientationColumns
    from .robot import Robot

LENGTH_UNITS = {"mm": 1.0, "m": 1000.0}  # millimetres per unit of a length column (--units)
ANGLE_UNITS = {"deg": 1.0, "rad": 180.0 / math.pi}  # degrees per unit of a revolute joint column (--angle-units)
DELIMITERS = (",", ";", "\t")
MAX_SHOWN = 12  # columns listed in one message; a wide file's header is abbreviated
MAX_IGNORED_SHOWN = 40  # ignored columns listed in the one line that names them


@dataclass(frozen=True)
class Columns:
    """What the user says about a file's columns (the options); None: calsim's default names."""

    joints: tuple[str, ...] | None = None  # one name per joint, chain order
    points: tuple[tuple[str, str, str], ...] | None = None  # (x, y, z) names per target
    units: str = "mm"  # unit of the points, prismatic joints and an unsuffixed sigma column
    angle_units: str = "deg"  # unit of the revolute joint columns
    sigma: str | None = None  # extra column carried as per-row sigma
    orientation: OrientationColumns | None = None  # full-pose rows: angle and sigma columns (models/orientation_columns.py)
    temperature: str | None = None  # column of each row's temperature, deg C (--temperature-column; read by models/dataset.py)

    def __post_init__(self):
        if self.units not in LENGTH_UNITS:
            raise InputError(f"unknown length unit {shorten(self.units)!r}; choose from {', '.join(LENGTH_UNITS)}")
        if self.angle_units not in ANGLE_UNITS:
            raise InputError(f"unknown angle unit {shorten(self.angle_units)!r}; choose from {', '.join(ANGLE_UNITS)}")

    @classmethod
    def parse(cls, joint_columns: str | None = None, point_columns: str | None = None, units: str = "mm",
              angle_units: str = "deg", sigma_column: str | None = None, temperature_column: str | None = None) -> Columns:
        """From the option texts ``a,b,c`` and ``x1,y1,z1;x2,y2,z2``."""
        joints = None
        if joint_columns is not None:
            joints = tuple(n.strip() for n in joint_columns.split(","))
            if not all(joints):
                raise InputError(f"--joint-columns must be comma-separated column names, got {shorten(joint_columns)!r}")
        points = None
        if point_columns is not None:
            groups = [tuple(n.strip() for n in g.split(",")) for g in point_columns.split(";") if g.strip()]
            if not groups or any(len(g) != 3 or not all(g) for g in groups):
                raise InputError(f"--point-columns must be 'x,y,z' column names, several targets separated by ';', got {shorten(point_columns)!r}")
            points = tuple(groups)
        sigma = None if sigma_column is None else sigma_column.strip()
        if sigma == "":
            raise InputError("--sigma-column must name a column")
        temperature = None if temperature_column is None else temperature_column.strip()
        if temperature == "":
            raise InputError("--temperature-column must name a column")
        return cls(joints, points, units.strip().lower(), angle_units.strip().lower(), sigma, temperature=temperature)


@dataclass(frozen=True)
class ColumnMap:
    """The columns a file's values are taken from, resolved against its header."""

    joints: tuple[str, ...]  # header names, chain order
    points: tuple[tuple[str, str, str], ...]  # header names per target
    sigma: str | None
    ignored: tuple[str, ...]  # header names not used
    units: str
    angle_units: str
    prismatic: tuple[bool, ...]  # per joint: a length column (units) rather than an angle

    def describe(self) -> dict:
        """JSON-ready record for result.json."""
        out = {
            "joints": list(self.joints),
            "points": [list(p) for p in self.points],
            "units": self.units,
            "angle_units": self.angle_units,
            "ignored": list(self.ignored),
        }
        if any(self.prismatic):
            out["prismatic"] = [bool(p) for p in self.prismatic]
        if self.sigma is not None:
            out["sigma"] = self.sigma
        return out


def sniff_delimiter(header_line: str) -> str:
    """The delimiter of a header line: the most frequent of ',', ';' and tab (',' if none occurs)."""
    counts = [header_line.count(d) for d in DELIMITERS]
    return DELIMITERS[int(np.argmax(counts))] if max(counts) else ","


def table_rows(lines: Iterable[str]) -> Iterator[tuple[int, list[str], str]]:
    """(1-based line number, fields, delimiter) of each non-blank, non-comment line; the delimiter is the header's."""
    reader = None
    for number, text in enumerate(lines, start=1):
        stripped = text.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if reader is None:
            reader = sniff_delimiter(text)
        yield number, next(csv.reader([text.rstrip("\r\n")], delimiter=reader)), reader


def _shown(names: Iterable[str], sep: str = ",", limit: int = MAX_SHOWN) -> str:
    """Column names as a message lists them: at most ``limit``, each shortened (csv_numbers.shorten)."""
    names = list(names)
    head = sep.join(shorten(n) for n in names[:limit])
    return head + (f"{sep}... ({len(names)} columns)" if len(names) > limit else "")


def _default_joint_names(n_joints: int, prismatic) -> list[str]:
    return [f"q{i + 1}_{'mm' if p else 'deg'}" for i, p in zip(range(n_joints), prismatic)]


def resolve(header: list[str], columns: Columns, where, robot: Robot | None = None, n_joints: int | None = None) -> tuple[ColumnMap, list[int]]:
    """The column map of ``header`` and the column index of each mapped value, in the order
    joints, points (x, y, z per target), sigma. ``robot`` (or ``n_joints``) fixes the joint count
    and names; without either, the joints are the file's consecutive ``q1_deg, q2_deg, ...``."""
    lower: dict[str, list[int]] = {}
    for i, name in enumerate(header):
        lower.setdefault(name.lower(), []).append(i)
    if robot is not None:
        n_joints = robot.n_joints
    prismatic = [bool(p) for p in robot.prismatic] if robot is not None else [False] * (n_joints or 0)

    def index(name: str, what: str, hint: str) -> int:
        found = lower.get(name.lower(), [])
        if not found:
            raise InputError(f"{where}: the header is missing {shorten(name)} (a {what} column); the file's columns are {_shown(header)}{hint}")
        if len(found) > 1:
            raise InputError(f"{where}: column {shorten(name)} appears {len(found)} times in the header (columns {', '.join(str(i + 1) for i in found)}); name each column once")
        return found[0]

    joint_names = _joint_names(header, lower, columns, where, robot, n_joints, prismatic)
    if robot is None and n_joints is None:
        prismatic = [h.lower().endswith("_mm") for h in joint_names]
    point_names = _point_names(header, lower, columns, where)
    join_hint = "; name the joint columns with --joint-columns a,b,..."
    point_hint = "; name the point columns with --point-columns x,y,z[;x2,y2,z2;...]"
    picks = [index(n, "joint", join_hint) for n in joint_names]  # e.g. a --joint-columns name the file lacks
    picks += [index(n, "point", point_hint) for group in point_names for n in group]
    if columns.sigma is not None:
        picks.append(index(columns.sigma, "--sigma-column", ""))
    if len(set(picks)) != len(picks):
        twice = sorted({header[i] for i in picks if picks.count(i) > 1})
        raise InputError(f"{where}: column {shorten(twice[0])} is named twice among the joint / point / sigma columns; each column holds one quantity")
    ignored = tuple(h for i, h in enumerate(header) if i not in set(picks))
    mapping = ColumnMap(tuple(header[i] for i in picks[: len(joint_names)]),
                        tuple(tuple(header[i] for i in picks[len(joint_names) + 3 * k: len(joint_names) + 3 * k + 3]) for k in range(len(point_names))),
                        None if columns.sigma is None else header[picks[-1]], ignored, columns.units, columns.angle_units, tuple(prismatic))
    return mapping, picks


def _joint_names(header, lower, columns: Columns, where, robot, n_joints, prismatic) -> list[str]:
    """The joint column names: the option's, calsim's ``q{i}_deg`` / ``q{i}_mm``, or the robot's joint names."""
    if columns.joints is not None:
        if n_joints is not None and len(columns.joints) != n_joints:
            raise InputError(f"--joint-columns names {len(columns.joints)} columns, the robot has {n_joints} joints")
        return list(columns.joints)
    if n_joints is None:  # no robot: calsim's consecutive q1_deg, q2_deg, ... (q{i}_mm for a slide)
        names = []
        while True:
            i = len(names) + 1
            name = next((n for n in (f"q{i}_deg", f"q{i}_mm") if n in lower), None)
            if name is None:
                break
            names.append(name)
        if names:
            return names
        raise InputError(f"{where}: no joint columns q1_deg, q2_deg, ... in the header ({_shown(header)}); "
                         "name the joint columns with --joint-columns a,b,... (and --angle-units rad if they are radians)")
    own = _default_joint_names(n_joints, prismatic)
    if all(n in lower for n in own):
        return own
    if robot is not None and any(j.name for j in robot.joints) and all(n.lower() in lower for n in robot.joint_names):
        return list(robot.joint_names)
    found = [n for n in (f"q{i}_deg" for i in range(1, len(header) + 1)) if n in lower]
    if found and all(f"q{i}_deg" in lower for i in range(1, len(found) + 1)) and len(found) != n_joints:
        raise InputError(f"{where}: has {len(found)} joint columns, the robot has {n_joints} joints")
    named = robot is not None and any(j.name for j in robot.joints)
    expected = f"{own[0]}..{own[-1]}" + (f" or the robot's joint names {_shown(robot.joint_names)}" if named else "")
    missing = [n for n in own if n not in lower]
    raise InputError(f"{where}: header has no joint columns {expected} (missing {missing[0]}); the file's columns are {_shown(header)}; "
                     "name the joint columns with --joint-columns a,b,... (and --angle-units rad if they are radians)")


def _point_names(header, lower, columns: Columns, where) -> list[tuple[str, str, str]]:
    """The point column names: the option's, ``x_mm,y_mm,z_mm``, or ``x1_mm,...,xK_mm,yK_mm,zK_mm``."""
    if columns.points is not None:
        return list(columns.points)
    if any(n in lower for n in ("x_mm", "y_mm", "z_mm")):
        return [("x_mm", "y_mm", "z_mm")]
    groups = []
    while any(f"{a}{len(groups) + 1}_mm" in lower for a in "xyz"):
        k = len(groups) + 1
        groups.append((f"x{k}_mm", f"y{k}_mm", f"z{k}_mm"))
    if groups:
        return groups
    raise InputError(f"{where}: header has no point columns x_mm,y_mm,z_mm (or x1_mm,y1_mm,z1_mm,x2_mm,... for several targets); "
                     f"the file's columns are {_shown(header)}; name them with --point-columns x,y,z[;x2,y2,z2;...] (and --units m if they are metres)")


def convert(values: np.ndarray, mapping: ColumnMap) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Mapped values (N, J + 3K [+ 1]) -> joints (N, J) in deg / mm, points (N, 3K) mm, sigma (N,) mm or None."""
    j, k = len(mapping.joints), len(mapping.points)
    length, angle = LENGTH_UNITS[mapping.units], ANGLE_UNITS[mapping.angle_units]
    scale = np.where(mapping.prismatic, length, angle)
    joints = values[:, :j] if np.all(scale == 1.0) else values[:, :j] * scale  # mm / deg files: the values exactly as written
    points = values[:, j: j + 3 * k] * length if length != 1.0 else values[:, j: j + 3 * k]
    sigma = None
    if mapping.sigma is not None:
        name = mapping.sigma.lower()
        unit = 1.0 if name.endswith("_mm") else 1000.0 if name.endswith("_m") else length  # a suffix states the unit
        sigma = values[:, -1] * unit
    return joints, points, sigma


RADIAN_LIKE_MAX = 2 * math.pi + 0.05  # every |q| within this (and a sweep, below) reads as radians written as degrees
RADIAN_LIKE_SWEEP = 1.0  # ... when some joint sweeps at least this much (about 57 deg as radians; 1 deg as degrees)
DEGREE_LIKE_MIN = 4 * math.pi  # a radian reading beyond two turns: degrees given --angle-units rad
MIN_UNIT_ROWS = 20  # rows needed before the radian guess is made (a few poses near home prove nothing)


def check_angle_units(values: np.ndarray, mapping: ColumnMap, where) -> None:
    """Refuse revolute joint columns whose values contradict ``mapping.angle_units`` (issue 26 item 6).

    ``values``: (N, J + ...) the mapped values as read, file units. Read as degrees, columns whose
    every |q| is within RADIAN_LIKE_MAX while some joint sweeps RADIAN_LIKE_SWEEP or more over
    MIN_UNIT_ROWS rows are radians: a degree campaign moving each joint by at most 6 deg could not
    identify an arm anyway. Read as radians, a |q| beyond DEGREE_LIKE_MIN (two turns) is degrees.
    Refused rather than warned, as a length-unit slip is (optim/report.py check_dataset): the fit of
    a unit slip ends with exit 0 and a confidently wrong arm (issue 26: f3_x_mm = 8953 mm).
    """
    revolute = ~np.asarray(mapping.prismatic, bool)
    q = values[:, : len(mapping.joints)][:, revolute]
    if q.size == 0:
        return
    largest = float(np.max(np.abs(q)))
    if mapping.angle_units == "deg" and len(q) >= MIN_UNIT_ROWS and largest <= RADIAN_LIKE_MAX:
        if float(np.max(np.ptp(q, axis=0))) >= RADIAN_LIKE_SWEEP:
            raise InputError(f"{where}: joint columns look like radians (max |q| {largest:.2f} over {len(q)} rows); add --angle-units rad")
    if mapping.angle_units == "rad" and largest > DEGREE_LIKE_MIN:
        raise InputError(
            f"{where}: joint columns look like degrees (max |q| {largest:.4g} over {len(q)} rows, beyond two turns in radians); "
            "drop --angle-units rad (degrees are the default)"
        )


def column_warnings(*files: tuple) -> list[str]:
    """One line per distinct set of ignored columns among the files read, naming the files.

    ``files``: (path, Dataset or None) pairs; a dataset's ``columns["ignored"]`` are its unread columns."""
    seen: dict[tuple[str, ...], list[str]] = {}
    for path, data in files:
        ignored = tuple((data.columns if data is not None else {}).get("ignored", ()))
        if ignored:
            seen.setdefault(ignored, []).append(str(path))
    return [f"{' and '.join(paths)}: ignored column(s) {_shown(cols, ', ', MAX_IGNORED_SHOWN)}" for cols, paths in seen.items()]
