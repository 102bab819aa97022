"""Measurement datasets: a CSV of joint angles and measured points plus a JSON sidecar.

CSV header ``q1_deg,...,qJ_deg,x_mm,y_mm,z_mm`` (``q{i}_mm`` for a prismatic joint: its travel in
mm), one row per pose, positions in the robot base frame. Reading finds the columns by name
(models/columns.py: any order and case, other layouts through a ``Columns`` mapping with units,
``#`` comments, ``,`` / ``;`` / tab); the Dataset holds degrees (mm for a slide) and mm whatever
the file's units, and its ``meta["joint_units"]`` ("deg" / "mm" per joint) says which, in memory
and in the sidecar. The sidecar ``<stem>.json`` may hold ``robot``, ``tool_offset_mm``, ``noise``, ``seed`` and,
for simulated data, ``true_world`` (the measured World's description, docs/world.md) and, when
that world is only DH errors, ``true_error_table``. Target offsets are in DH frame J.

A temperature per row (deg C, the ``+thermal`` model's input, optim/idmodels/thermal.py) is read
from the column ``--temperature-column`` names (``Columns.temperature``), or from calsim's own ``temperature_c`` column when
the file has one; a dataset that holds temperatures writes them in a ``temperature_c`` column.

Several targets per pose (SMRs on a tool plate): columns ``x1_mm,y1_mm,z1_mm,...,xK_mm,yK_mm,zK_mm``
and the sidecar's ``tool_offsets_mm`` (K offsets, same order). In memory such a dataset has one
row per (pose, target), pose-major, each row's target given by ``Dataset.targets_mm``. Values are written with ``repr`` so reading a file back
gives exactly the numbers that were written. Output appears atomically: both files are written
to temporary names and renamed only when complete.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from calsim.files import documents, outputs
from .columns import Columns, check_angle_units, convert, resolve, table_rows
from .csv_numbers import CellReader, shorten
from calsim.files.exceptions import InputError
from calsim.files.limits import MAX_CELLS, MAX_CSV_BYTES, MAX_FILE_NUMBER, MAX_POSES, check_file_size

if TYPE_CHECKING:
    from .orientation_columns import FullPose
    from .robot import Robot
    from .world import World

TEMPERATURE_COLUMN = "temperature_c"  # calsim's name of the per-row temperature column, deg C
MAX_ROWS = MAX_POSES  # data rows read from one CSV; memory and time stay bounded (files/limits.py)
MAX_SIGMA_MM = 1000.0  # a sigma above 1 m describes no measurement: --noise-mm's bound (optim/misfit.py MAX_STATED_MM)
MIN_SIGMA_MM = 1e-6  # nor one below a nanometre (optim/misfit.py MIN_STATED_MM)


@dataclass(frozen=True, eq=False)
class Dataset:
    q_deg: np.ndarray  # (N, J) joint variables: degrees, mm for a prismatic joint (meta["joint_units"])
    points_mm: np.ndarray  # (N, 3) measured target positions, base frame, mm
    meta: dict = field(default_factory=dict)  # sidecar content
    sigma_mm: np.ndarray | None = None  # (N,) per-row measurement sigma from --sigma-column, mm; None: none given
    columns: dict = field(default_factory=dict)  # which file columns and units the values came from (models/columns.py)
    pose: FullPose | None = None  # full-pose rows: measured orientations and the six sigmas (models/orientation_columns.py)
    temperature_c: np.ndarray | None = None  # (N,) room temperature of each row, deg C (--temperature-column; +thermal); None: not given

    @property
    def joint_units(self) -> tuple[str, ...]:
        """(J,) "deg" or "mm" per joint column (sidecar / header ``joint_units``; default all degrees)."""
        return tuple(self.meta.get("joint_units") or ("deg",) * self.n_joints)

    @property
    def q(self) -> np.ndarray:
        """(N, J) joint variables: rad, mm for a prismatic joint."""
        if "mm" not in self.meta.get("joint_units", ()):
            return np.deg2rad(self.q_deg)
        return np.where(np.array(self.joint_units) == "mm", self.q_deg, np.deg2rad(self.q_deg))

    @property
    def n(self) -> int:
        return self.q_deg.shape[0]

    @property
    def n_joints(self) -> int:
        return self.q_deg.shape[1]

    @property
    def n_targets(self) -> int:
        """Targets measured per pose: the sidecar's ``tool_offsets_mm`` count, else 1."""
        return len(self.meta["tool_offsets_mm"]) if "tool_offsets_mm" in self.meta else 1

    @property
    def n_poses(self) -> int:
        """Joint configurations; rows are (pose, target) pairs, pose-major."""
        return self.n // self.n_targets

    @property
    def targets_mm(self) -> np.ndarray | None:
        """(N, 3) each row's target offset in DH frame J, mm, for several targets per pose; None for one."""
        if "tool_offsets_mm" not in self.meta:
            return None
        offsets = np.asarray(self.meta["tool_offsets_mm"], dtype=float)
        if self.n % len(offsets):
            raise InputError(f"{self.n} rows are not whole poses of {len(offsets)} targets each")
        return np.tile(offsets, (self.n // len(offsets), 1))

    @property
    def true_error_table(self) -> np.ndarray | None:
        table = self.meta.get("true_error_table")
        return None if table is None else np.asarray(table, dtype=float)

    def true_world(self, robot: Robot) -> World | None:
        """The simulated world on the nominal ``robot`` (sidecar ``true_world``, else the DH-only
        world of ``true_error_table``); None for real data."""
        from .world import World  # imported when asked: reading a CSV (and `calsim --help`) needs no World

        if self.meta.get("true_world") is not None:
            return World.from_description(robot, self.meta["true_world"])
        table = self.true_error_table
        return None if table is None else World.from_error_table(robot, table)




def header(n_joints: int, n_targets: int = 1, joint_units=None) -> list[str]:
    """CSV columns: q1_deg..qJ_deg (``qi_mm`` where ``joint_units[i]`` is "mm": a prismatic joint),
    then x_mm,y_mm,z_mm, or x1_mm,y1_mm,z1_mm,...,xK_mm,yK_mm,zK_mm for K >= 2 targets."""
    if n_targets == 1:
        points = ["x_mm", "y_mm", "z_mm"]
    else:
        points = [f"{axis}{k + 1}_mm" for k in range(n_targets) for axis in "xyz"]
    units = joint_units or ("deg",) * n_joints
    return [f"q{i + 1}_{units[i]}" for i in range(n_joints)] + points


def sidecar_path(csv_path: Path) -> Path:
    path = Path(csv_path)
    return path.with_suffix(".json") if path.name not in ("", "..") else path  # no file name: check_target refuses it


def dataset_inputs(label: str, path: Path | None) -> list[tuple[str, Path]]:
    """(label, path) of a measurement CSV and its sidecar, for ``outputs.check_outputs``."""
    if path is None:
        return []
    return [(label, Path(path)), (f"{label}'s sidecar", sidecar_path(path))]


def dataset_outputs(label: str, path: Path) -> list[tuple[str, Path]]:
    """(label, path) of a measurement CSV to be written and its sidecar."""
    return [(label, Path(path)), (f"{label}'s sidecar", sidecar_path(path))]


def dataset_texts(path: Path, dataset: Dataset) -> dict[Path, str]:
    """The measurement CSV (and its sidecar when there is metadata) as texts, keyed by path."""
    path = Path(path)
    check_finite(dataset, path)
    k = dataset.n_targets
    if dataset.n % k:
        raise ValueError(f"{dataset.n} rows are not whole poses of {k} targets each")
    q_deg, points = dataset.q_deg[::k], dataset.points_mm.reshape(-1, 3 * k)  # one line per pose
    if k > 1 and not np.array_equal(np.repeat(q_deg, k, axis=0), dataset.q_deg):
        raise ValueError("rows of a several-target dataset must repeat each pose once per target")
    lines = [",".join(header(dataset.n_joints, k, dataset.joint_units) + ([TEMPERATURE_COLUMN] if dataset.temperature_c is not None else []))]
    temperature = [()] * len(q_deg) if dataset.temperature_c is None else [(t,) for t in dataset.temperature_c[::k]]
    for q_row, p_row, t_row in zip(q_deg, points, temperature):
        lines.append(",".join(repr(float(v)) for v in (*q_row, *p_row, *t_row)))
    files = {path: "\n".join(lines) + "\n"}
    if dataset.meta:
        files[sidecar_path(path)] = json.dumps(dataset.meta, indent=2) + "\n"
    return files


def write_dataset(path: Path, dataset: Dataset) -> None:
    path = Path(path)
    outputs.check_target(path)
    outputs.write_files(dataset_texts(path, dataset))
    if not dataset.meta and sidecar_path(path).is_file():
        os.unlink(sidecar_path(path))  # a stale sidecar would describe other data


def check_finite(dataset: Dataset, path) -> None:
    """A dataset is never written with NaN or infinite values."""
    for what, values in (("joint angles", dataset.q_deg), ("positions", dataset.points_mm)):
        if not np.all(np.isfinite(values)):
            raise InputError(f"refusing to write {path}: its {what} hold NaN or infinite values (an option out of range?)")


def read_number_table(path: Path, what: str = "file", max_rows: int = MAX_ROWS, select=None) -> tuple[list[str], np.ndarray]:
    """A CSV of finite numbers under one header line: (column names, (rows, columns) values).

    ``select(names) -> column indices``: read only those columns (the values come in that order;
    other columns may hold anything, e.g. a time stamp); default all. Lines starting with ``#`` are
    comments, the delimiter (',', ';' or tab) is the header line's (models/columns.py: table_rows);
    ';' and tab files may write decimal commas, one decimal mark per file (models/csv_numbers.py).
    Bad content (unreadable, not UTF-8, empty, ragged, non-numeric, mixed decimal marks, NaN or inf)
    is an InputError naming the line and column. The file is read row by row and refused as soon as
    it holds more than ``max_rows`` data rows, so memory stays bounded whatever the file's size.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such {what}: {path}")
    check_file_size(path.stat().st_size, path, what, MAX_CSV_BYTES)  # bounded memory: files/limits.py
    rows: list[list[float]] = []
    names: list[str] | None = None
    picks: list[int] = []
    picked: list[str] = []  # the picked columns' names
    cells: CellReader | None = None
    line = 0
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:  # -sig: spreadsheet exports start with a BOM
            for line, row, delimiter in table_rows(documents.bounded_lines(fh, path)):
                if names is None:
                    names = [h.strip() for h in row]
                    picks = list(range(len(names))) if select is None else list(select(names))
                    max_rows = min(max_rows, max(MAX_CELLS // len(names), 1))  # wide rows: fewer of them (bounded memory)
                    cells = CellReader(delimiter, path)
                    picked = [names[i] for i in picks]
                    continue
                if len(rows) >= max_rows:
                    raise InputError(
                        f"{path}: more than {max_rows} data rows; calsim reads at most {max_rows} poses from one file "
                        "so that memory and run time stay bounded"
                    )
                rows.append(_number_row(row, names, picks, picked, line, path, cells))
    except UnicodeDecodeError:
        raise InputError(_not_utf8(path)) from None
    except csv.Error as exc:
        detail = "it holds a NUL character: not a text file" if "NUL" in str(exc) else shorten(" ".join(str(exc).split()))
        raise InputError(f"{path}: cannot read line {line + 1}: {detail}") from None
    except OSError as exc:
        where = f" near line {line + 1}" if line else ""
        raise InputError(f"{path}: cannot read{where} ({exc.strerror or 'input/output error'})") from None
    if names is None:
        raise InputError(f"{path}: empty file")
    if not rows:
        raise InputError(f"{path}: no data rows")
    return names, np.array(rows, dtype=float).reshape(len(rows), len(picks))


def _not_utf8(path: Path) -> str:
    """The message for a file that is not UTF-8 text: the line and the first byte that is not (the file is within MAX_CSV_BYTES)."""
    data = path.read_bytes()
    start = 3 if data.startswith(b"\xef\xbb\xbf") else 0
    try:
        data[start:].decode("utf-8")
        return f"{path}: cannot read: not UTF-8 text"
    except UnicodeDecodeError as exc:
        at = start + exc.start
    line = data.count(b"\n", 0, at) + 1
    return (f"{path}: cannot read line {line}: byte 0x{data[at]:02x} is not UTF-8 text; "
            "save the file as UTF-8 (a spreadsheet's 'CSV UTF-8')")


def _number_row(row: list[str], names: list[str], picks: list[int], picked: list[str], line: int, path: Path, cells: CellReader) -> list[float]:
    """The picked cells of one data row as floats; ``picked``: their column names."""
    if len(row) != len(names):
        raise InputError(f"{path}: line {line} has {len(row)} fields, expected {len(names)}")
    return cells.row([row[i] for i in picks], line, picked)


def read_sidecar(path: Path, n_joints: int | None = None) -> dict:
    """The sidecar ``<stem>.json`` of a measurement CSV, read bounded (files/documents.py); {} if none.

    ``n_joints``: check its content too (``check_sidecar``); else ``read_dataset`` checks it.
    """
    side = sidecar_path(path)
    if not side.is_file():
        return {}
    meta = documents.read_json_file(side, f"no such sidecar: {side}", "sidecar")
    if not isinstance(meta, dict):
        raise InputError(f"{side}: must hold a JSON object")
    if n_joints is not None:
        check_sidecar(meta, n_joints, side)
    return meta


def read_dataset(path: Path, n_joints: int | None = None, *, robot: Robot | None = None, columns: Columns | None = None, targets_mm=None) -> Dataset:
    """Read a measurement CSV (and its sidecar if present). Raises InputError on bad content.

    Columns are found by name (models/columns.py): ``columns`` (the --joint-columns, --point-columns,
    --units, --angle-units and --sigma-column options) or calsim's names; ``robot`` gives the joint
    count, the prismatic joints and the joint names (``n_joints`` the count alone). The Dataset
    holds degrees and mm whatever the file's units, and records the mapping in ``columns``.
    ``targets_mm`` (K, 3): the offsets (DH frame J, mm) of a file's K >= 2 point groups when its
    sidecar gives no ``tool_offsets_mm`` (``--targets``); they join ``meta`` in memory.
    ``columns.temperature``: the column of each row's temperature, deg C (``--temperature-column``);
    default calsim's ``temperature_c`` when the file has one.
    """
    path = Path(path)
    spec = Columns() if columns is None else columns
    temperature_column = spec.temperature
    resolved = []
    found_temperature = []

    def select(header):
        mapping, picks = resolve(header, spec, path, robot=robot, n_joints=n_joints)
        resolved.append(mapping)
        column = _temperature_index(header, temperature_column, path)
        if column is not None and column in picks:
            raise InputError(f"{path}: column {header[column]} (--temperature-column) is already read as a joint / point / sigma column")
        found_temperature.append(column)
        return picks + ([] if column is None else [column])

    _, values = read_number_table(path, "dataset file", select=select)
    mapping = resolved[0]
    temperature = None
    if found_temperature[0] is not None:
        temperature, values = values[:, -1], values[:, :-1]
        if not np.all(np.abs(temperature) <= MAX_TEMPERATURE_C):
            raise InputError(f"{path}: temperature column holds {float(np.max(np.abs(temperature))):g}; temperatures are deg C within +-{MAX_TEMPERATURE_C:g}")
    joints = len(mapping.joints)
    targets = len(mapping.points)
    check_angle_units(values, mapping, path)
    q, points, sigma = convert(values, mapping)
    if sigma is not None and not np.all(sigma > 0):
        raise InputError(f"{path}: column {shorten(mapping.sigma)} (--sigma-column) must hold positive sigmas, got {float(np.min(sigma)):g}")
    meta = read_sidecar(path)
    if meta:
        check_sidecar(meta, joints, sidecar_path(path))
    if sigma is not None:
        check_sigmas(sigma, path, mapping.sigma)
    if targets_mm is not None and targets > 1:
        if "tool_offsets_mm" in meta:
            raise InputError(f"{path}: its sidecar gives the targets' tool_offsets_mm already; drop --targets")
        if len(targets_mm) != targets:
            raise InputError(f"{path}: has {targets} point groups (targets) per pose, --targets gives {len(targets_mm)} offsets")
        meta = {**meta, "tool_offsets_mm": np.asarray(targets_mm, float).tolist()}
    given = len(meta.get("tool_offsets_mm", [None]))
    if given != targets:
        raise InputError(
            f"{path}: has {targets} target(s) per pose ({3 * targets} position columns), its sidecar gives "
            f"{given if 'tool_offsets_mm' in meta else 'no'} tool_offsets_mm"
            + ("; give the targets' offsets with --targets 'x,y,z;x,y,z;...' or name one point with --point-columns" if "tool_offsets_mm" not in meta else "")
        )
    units = ["mm" if p else "deg" for p in mapping.prismatic]
    side = sidecar_path(path)
    if "mm" in units:  # the header is authoritative; a sidecar that says otherwise describes other data
        if meta.get("joint_units") not in (None, units):
            raise InputError(f"{side}: joint_units {meta['joint_units']} disagree with the header of {path} ({', '.join(units)})")
        meta = {**meta, "joint_units": units}
    elif meta.get("joint_units") is not None and "mm" in meta["joint_units"]:
        raise InputError(f"{side}: joint_units {meta['joint_units']} disagree with the header of {path} (all degrees)")
    pose = _full_pose(path, spec, targets, len(points))
    # several targets: one row per (pose, target), pose-major
    described = mapping.describe()
    if temperature is not None:
        name = next(n for n in described["ignored"] if n.lower() == (temperature_column or TEMPERATURE_COLUMN).lower())
        described = {**described, "ignored": [n for n in described["ignored"] if n != name], "temperature_c": name}
    return Dataset(
        np.repeat(q, targets, axis=0), points.reshape(-1, 3), meta,
        sigma_mm=None if sigma is None else np.repeat(sigma, targets), columns={**described, **({} if pose is None else spec.orientation.describe())},
        pose=pose, temperature_c=None if temperature is None else np.repeat(temperature, targets),
    )


def _full_pose(path: Path, spec: Columns, targets: int, n_rows: int):
    """The orientation columns of a full-pose file (--orientation-columns), else None."""
    if spec.orientation is None:
        return None
    if targets != 1:
        raise InputError(f"{path}: orientation columns describe one probe frame per pose; name one point with --point-columns")
    from .columns import LENGTH_UNITS
    from .orientation_columns import read_full_pose

    return read_full_pose(path, spec.orientation, LENGTH_UNITS[spec.units], n_rows, read_number_table)


MAX_TEMPERATURE_C = 200.0  # a room (or oven) temperature, deg C; beyond it the column is not temperatures


def _temperature_index(header: list[str], name: str | None, path) -> int | None:
    """Index of the temperature column: ``name`` (an InputError when missing), else calsim's ``temperature_c`` if present."""
    lower = [h.lower() for h in header]
    wanted = TEMPERATURE_COLUMN if name is None else name.strip().lower()
    if wanted in lower:
        return lower.index(wanted)
    if name is not None:
        raise InputError(f"{path}: the header has no column {name} (--temperature-column); the file's columns are {','.join(header[:12])}")
    return None


def _numbers(value, shape, bound: float = MAX_FILE_NUMBER) -> bool:
    """Whether ``value`` is an array of ``shape`` of finite numbers within +-``bound`` (no overflow downstream)."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    return array.shape == shape and bool(np.all(np.abs(array) <= bound))


def check_sidecar(meta, n_joints: int, where) -> None:
    """The sidecar fields calsim reads, with the types and shapes it needs; numbers finite and within
    +-MAX_FILE_NUMBER (files/limits.py), so none overflows the kinematics."""
    if not isinstance(meta, dict):
        raise InputError(f"{where}: must hold a JSON object")
    if "tool_offset_mm" in meta and not _numbers(meta["tool_offset_mm"], (3,)):
        raise InputError(f"{where}: tool_offset_mm must be three numbers within {MAX_FILE_NUMBER:g} mm")
    offsets = meta.get("tool_offsets_mm")
    if offsets is not None and not (isinstance(offsets, list) and offsets and _numbers(offsets, (len(offsets), 3))):
        raise InputError(f"{where}: tool_offsets_mm must be a list of [x, y, z] offsets (mm, within {MAX_FILE_NUMBER:g}), one per target")
    if offsets is not None and "tool_offset_mm" in meta:
        raise InputError(f"{where}: give tool_offset_mm (one target) or tool_offsets_mm (several), not both")
    if meta.get("true_error_table") is not None and not _numbers(meta["true_error_table"], (n_joints, 4)):
        raise InputError(f"{where}: true_error_table must be {n_joints} rows of 4 numbers")
    world = meta.get("true_world")
    if world is not None and not (
        isinstance(world, dict)
        and _numbers(world.get("dh_errors"), (n_joints, 4))
        and _numbers(world.get("base"), (6,))
        and _numbers(world.get("placements"), (n_joints, 6))
    ):
        raise InputError(f"{where}: true_world must hold dh_errors ({n_joints} x 4), base (6) and placements ({n_joints} x 6)")
    _check_noise(meta.get("noise"), where)
    _check_tracker(meta.get("tracker"), where)
    if "robot" in meta and not isinstance(meta["robot"], str):
        raise InputError(f"{where}: robot must be a preset name or a path")
    effects = meta.get("joint_effects")
    if effects is not None and not (isinstance(effects, dict) and isinstance(effects.get("compliance", {}), (dict, type(None)))):
        raise InputError(f"{where}: joint_effects must be an object whose compliance is an object")
    compliance = (effects or {}).get("compliance") or {}
    if "payload_kg" in compliance and not (_numbers(compliance["payload_kg"], ()) and compliance["payload_kg"] >= 0):
        raise InputError(f"{where}: joint_effects.compliance.payload_kg must be a number from 0 to {MAX_FILE_NUMBER:g} kg")
    if compliance.get("payload_com_mm") is not None and not _numbers(compliance["payload_com_mm"], (3,)):
        raise InputError(f"{where}: joint_effects.compliance.payload_com_mm must be three numbers (mm)")


NOISE_FIELDS = {  # sidecar "noise": the model's name -> its numeric fields and their upper bounds (sim/noise.py describe())
    "isotropic": {"sigma_mm": MAX_SIGMA_MM},
    "tracker": dict.fromkeys(("transverse_a_um", "transverse_b_um_per_m", "radial_a_um", "radial_b_um_per_m"), 1000.0 * MAX_SIGMA_MM),
}
MAX_TRACKER_MM = 100_000.0  # the tracker stands within 100 m of the robot (cli/options.py --tracker-pos)


def _check_noise(noise, where) -> None:
    """The sidecar's ``noise``: absent/null, or an object naming a known model with non-negative numbers in range."""
    if noise is None:
        return
    model = noise.get("model") if isinstance(noise, dict) else None
    if model not in NOISE_FIELDS:
        shown = repr(noise)[:80]
        raise InputError(f"{where}: noise must be an object with model = {' or '.join(map(repr, NOISE_FIELDS))}, got {shown}")
    for key, bound in NOISE_FIELDS[model].items():
        value = noise.get(key)
        number = isinstance(value, (int, float)) and not isinstance(value, bool) and bool(np.isfinite(value))
        if key in noise and not (number and 0 <= value <= bound):
            raise InputError(f"{where}: noise {key} must be a number from 0 to {bound:g}, got {repr(value)[:40]}")
    if model == "isotropic" and "sigma_mm" not in noise:
        raise InputError(f"{where}: an isotropic noise needs sigma_mm")


def _check_tracker(tracker, where) -> None:
    """The sidecar's ``tracker``: absent/null, or position_mm (3) within 100 m and an optional rpy_deg (3)."""
    if tracker is None:
        return
    if not (isinstance(tracker, dict) and _numbers(tracker.get("position_mm"), (3,), MAX_TRACKER_MM)):
        raise InputError(f"{where}: tracker must hold position_mm = three numbers within {MAX_TRACKER_MM:g} mm")
    if "rpy_deg" in tracker and not _numbers(tracker["rpy_deg"], (3,), 3600.0):
        raise InputError(f"{where}: tracker rpy_deg must be three angles within 3600 deg")


def check_sigmas(sigma: np.ndarray, path, column: str) -> None:
    """A --sigma-column's values (N,) mm, positive already: from MIN_SIGMA_MM to MAX_SIGMA_MM, like a stated --noise-mm."""
    if np.min(sigma) < MIN_SIGMA_MM:
        row = int(np.argmin(sigma)) + 1
        raise InputError(f"{path}: column {column} (--sigma-column) holds a sigma of {float(np.min(sigma)):g} mm (data row {row}); "
                         f"at least {MIN_SIGMA_MM:g} mm (no instrument measures below a nanometre)")
    if np.max(sigma) > MAX_SIGMA_MM:
        row = int(np.argmax(sigma)) + 1
        raise InputError(
            f"{path}: column {column} (--sigma-column) holds a sigma of {float(np.max(sigma)):g} mm (data row {row}); "
            f"at most {MAX_SIGMA_MM:g} mm (a noise sigma above 1 m describes no measurement)"
        )
