"""Full-pose measurements: the orientation columns of a measurement CSV and their noise.

A 6-DoF probe (a laser tracker's T-Mac) reports, per row, the probe frame's orientation as three
Euler angles beside the point. ``OrientationColumns`` is what the user states about them
(``--orientation-columns``, ``--orientation-convention``, ``--orientation-units``,
``--sigma-columns``, and the fallback noise ``--noise-mm`` / ``--orientation-noise-deg``);
``read_full_pose`` reads them into a ``FullPose`` the identification problem whitens with
(optim/full_pose.py, docs/identification.md "Full-pose measurements").

Convention strings are scipy Rotation's: three axis letters, upper case for intrinsic rotations
(``"XYZ"``: R = Rx(a) Ry(b) Rz(c), each turn about the already turned axes), lower case for
extrinsic ones (``"xyz"``: R = Rz(c) Ry(b) Rx(a), about fixed axes). Angles a, b, c are the three
columns in order. The measured frame maps probe coordinates into the measurement frame.

Noise: with ``--sigma-columns`` six per-row standard deviations (x, y, z in the point unit, then
the three angles in the angle unit, per Euler angle, as a tracker reports them); otherwise one
stated sigma per position axis (mm) and one per axis of the frame's rotation (deg), the same for
every row. The stated one is not per Euler angle on purpose: near gimbal lock (the middle angle
near +-90 deg for XYZ) a fixed per-angle sigma would claim the outer two angles' sum (or
difference) known far better than the frame itself, and weight those rows up to 1/cos(middle)
times. A sigma must be finite and above 0.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from calsim.files.exceptions import InputError

ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}  # radians per unit of an orientation column
CONVENTION_PATTERN = re.compile(r"^(?:[XYZ]{3}|[xyz]{3})$")
DEFAULT_CONVENTION = "XYZ"  # the IPA UR10 data's intrinsic XYZ (their README)


def check_convention(text: str) -> str:
    """A scipy convention string (``XYZ`` intrinsic, ``xyz`` extrinsic, no axis twice in a row), else InputError."""
    conv = str(text).strip()
    if not CONVENTION_PATTERN.match(conv) or conv[0] == conv[1] or conv[1] == conv[2]:
        raise InputError(
            f"unknown orientation convention {text!r}; give three axis letters as scipy's Rotation does: "
            "upper case for intrinsic (XYZ, ZYX, ZYZ, ...), lower case for extrinsic (xyz, zyx, ...)"
        )
    return conv


def _names(text: str | None, count: int, option: str) -> tuple[str, ...] | None:
    if text is None:
        return None
    names = tuple(p.strip() for p in str(text).split(","))
    if len(names) != count or not all(names):
        raise InputError(f"{option} takes {count} column names separated by commas, got {text!r}")
    if len({n.lower() for n in names}) != count:
        raise InputError(f"{option} names a column twice: {text!r}")
    return names


def _positive(value, option: str, unit: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{option} must be a finite number above 0 {unit}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class OrientationColumns:
    """What the user states about a file's orientation columns and the noise that whitens them."""

    angles: tuple[str, str, str]  # the three Euler-angle columns, in the convention's order
    convention: str = DEFAULT_CONVENTION  # scipy Rotation convention (upper: intrinsic, lower: extrinsic)
    units: str = "deg"  # unit of the angle columns and of their sigma columns
    sigmas: tuple[str, ...] | None = None  # six per-row sigma columns: x, y, z (point unit), then the three angles
    noise_mm: float | None = None  # stated position sigma per axis, mm (used without sigma columns)
    noise_deg: float | None = None  # stated orientation sigma per Euler angle, deg (used without sigma columns)

    @classmethod
    def parse(cls, columns: str | None, convention: str = DEFAULT_CONVENTION, units: str = "deg", sigma_columns: str | None = None,
              noise_mm: float | None = None, noise_deg: float | None = None) -> OrientationColumns | None:
        """The command-line options; None when no orientation column is named (the position-only path)."""
        if columns is None:
            if sigma_columns is not None:
                raise InputError("--sigma-columns gives the sigmas of full-pose rows; name the angles with --orientation-columns too")
            return None
        angles = _names(columns, 3, "--orientation-columns")
        unit = str(units).strip().lower()
        if unit not in ANGLE_UNITS:
            raise InputError(f"unknown orientation unit {units!r}; choose from {', '.join(ANGLE_UNITS)}")
        spec = cls(angles, check_convention(convention), unit, _names(sigma_columns, 6, "--sigma-columns"),
                   _positive(noise_mm, "--noise-mm", "mm"), _positive(noise_deg, "--orientation-noise-deg", "deg"))
        if spec.sigmas is None and (spec.noise_mm is None or spec.noise_deg is None):
            raise InputError("full-pose rows are weighted by their noise: give --sigma-columns (six per-row sigmas), "
                             "or --noise-mm and --orientation-noise-deg")
        return spec

    @property
    def names(self) -> tuple[str, ...]:
        """Every column read from the file: the angles, then the sigma columns if any."""
        return self.angles + (self.sigmas or ())

    def describe(self) -> dict:
        out = {"orientation": list(self.angles), "orientation_convention": self.convention, "orientation_units": self.units}
        if self.sigmas is not None:
            out["sigma_columns"] = list(self.sigmas)
        else:
            out["noise_mm"], out["orientation_noise_deg"] = self.noise_mm, self.noise_deg
        return out


@dataclass(frozen=True, eq=False)
class FullPose:
    """Per row: the measured probe orientation and the noise of the six measured numbers."""

    angles_rad: np.ndarray  # (N, 3) Euler angles in ``convention``, rad
    convention: str  # scipy Rotation convention string
    sigma_mm: np.ndarray  # (N, 3) position sigma per axis of the measurement frame, mm
    sigma_rad: np.ndarray  # (N, 3) sigma of each Euler angle (per_angle) or of each rotation axis, rad
    per_angle: bool = True  # True: sigma_rad per Euler angle (sigma columns); False: per axis of the measurement frame

    @property
    def n(self) -> int:
        return len(self.angles_rad)

    @property
    def rotations(self) -> np.ndarray:
        """(N, 3, 3) measured probe frames in the measurement frame."""
        from scipy.spatial.transform import Rotation  # scipy: only when full-pose data are read

        return Rotation.from_euler(self.convention, self.angles_rad).as_matrix()

    def subset(self, keep) -> FullPose:
        return FullPose(self.angles_rad[keep], self.convention, self.sigma_mm[keep], self.sigma_rad[keep], self.per_angle)


def full_pose(values: np.ndarray, spec: OrientationColumns, length_unit_mm: float, path) -> FullPose:
    """Rows of ``spec.names`` values (N, 3 or 9) in file units -> FullPose; a sigma <= 0 is an InputError naming its row."""
    scale = ANGLE_UNITS[spec.units]
    angles = values[:, :3] * scale
    if spec.sigmas is None:
        n = len(values)
        return FullPose(angles, spec.convention, np.full((n, 3), spec.noise_mm), np.full((n, 3), math.radians(spec.noise_deg)), per_angle=False)
    sig = values[:, 3:9]
    bad = np.argwhere(~(sig > 0))
    if len(bad):
        row, col = (int(v) for v in bad[0])
        raise InputError(f"{path}: row {row + 1}, column {spec.sigmas[col]} (--sigma-columns) holds sigma {sig[row, col]:g}; "
                         "a standard deviation must be above 0")
    return FullPose(angles, spec.convention, sig[:, :3] * length_unit_mm, sig[:, 3:] * scale)


def read_full_pose(path: Path, spec: OrientationColumns, length_unit_mm: float, n_rows: int, read_table) -> FullPose:
    """The orientation (and sigma) columns of ``path`` by name; ``read_table(path, what, select=...)`` is the dataset's number reader."""
    where = Path(path)

    def select(header):
        lower = [h.strip().lower() for h in header]
        missing = [name for name in spec.names if name.lower() not in lower]
        if missing:
            shown = ", ".join(header[:12]) + (", ..." if len(header) > 12 else "")
            raise InputError(f"{where}: no column {missing[0]} (--orientation-columns / --sigma-columns); the file has {shown}")
        return [lower.index(name.lower()) for name in spec.names]

    _, values = read_table(where, "dataset file", select=select)
    if len(values) != n_rows:
        raise InputError(f"{where}: read {len(values)} orientation rows for {n_rows} positions")
    return full_pose(values, spec, length_unit_mm, where)
