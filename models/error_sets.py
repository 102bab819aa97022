"""Error sets: named descriptions of how the actual arm deviates from its nominal one.

``ERROR_SETS`` is the one table of them (``table2``, ``zero``, ``random``, ``realistic``);
``make_world`` builds the actual arm (a ``World``) of any set, ``make_error_table`` the DH table
of the sets that are only DH errors.

An error table is (J, 4) in the seed's Table-2 column order, (da mm, dalpha rad, dtheta rad,
dd mm); flattened joint-major it is the parameter vector the identifiers search, named
``da1, dalpha1, dtheta1, dd1, ..., ddJ``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from calsim.files.exceptions import InputError
from .robot import Robot

if TYPE_CHECKING:
    from .world import World

COLUMNS = ("da", "dalpha", "dtheta", "dd")
UNITS = ("mm", "rad", "rad", "mm")
LENGTH_COLUMNS = np.array([True, False, False, True])  # which columns are lengths (mm)

# The seed's Table 2 (KUKA KR10 R1420 geometric errors).
TABLE2 = np.array(
    [
        [-0.16, -0.01, -0.02, 0.18],
        [-0.04, 0.00, 0.01, -0.13],
        [-0.01, 0.03, 0.00, 0.21],
        [0.11, -0.01, -0.03, -0.06],
        [0.22, 0.00, 0.01, 0.05],
        [0.05, -0.02, -0.02, 0.08],
    ]
)
SEED_LENGTH_MM = 0.25  # the seed's random-error magnitudes, U[-0.25, 0.25] mm
SEED_ANGLE_RAD = 0.05  # and U[-0.05, 0.05] rad
DEFAULT_ERROR_SEED = 0  # the arm of a seeded set (random, realistic) when no seed is given: one arm per campaign, whatever --seed (issue 17)
ERROR_STREAM = 0x45525253  # tags the random error set's stream ("ERRS")
REALISTIC_STREAM = 0x5245414C  # tags the realistic error set's stream ("REAL")


def error_set_rng(seed: int) -> np.random.Generator:
    """The generator of a seeded random error set.

    Its own stream: the identifiers draw their starting swarm from default_rng(seed) over the
    same box, and with one shared stream particle 0 would start exactly on the true errors.
    """
    return np.random.default_rng(np.random.SeedSequence([seed, ERROR_STREAM]))


def realistic_rng(seed: int) -> np.random.Generator:
    """The generator of a seeded realistic error set (a stream of its own, like ``error_set_rng``)."""
    return np.random.default_rng(np.random.SeedSequence([seed, REALISTIC_STREAM]))


def param_names(n_joints: int) -> list[str]:
    return [f"{c}{i + 1}" for i in range(n_joints) for c in COLUMNS]


def length_mask(n_joints: int) -> np.ndarray:
    """(4J,) True where the parameter is a length in mm, False where it is an angle in rad."""
    return np.tile(LENGTH_COLUMNS, n_joints)


@dataclass(frozen=True)
class Tolerances:
    """Half-widths of the realistic error set: every error is drawn uniformly in [-bound, +bound].

    Machining and assembly tolerances of a KR10-class arm (docs/world.md gives the sources).
    """

    zero_offset_rad: float = math.radians(0.03)  # dtheta: joint zero (mastering) offset, 0.03 deg
    length_mm: float = 0.1  # da, dd: link lengths and offsets
    twist_rad: float = 1.0e-4  # dalpha: perpendicularity / parallelism of consecutive axes, 0.1 mrad
    frame_shift_mm: float = 0.05  # p_1..p_{J-1} translation: bearing seat / assembly offsets
    frame_tilt_rad: float = 1.0e-4  # p_1..p_{J-1} rotation: axis tilts (also between parallel axes)
    base_shift_mm: float = 0.1  # b translation: axis 1 against the mounting face / base frame
    base_tilt_rad: float = 1.0e-4  # b rx, ry: axis 1 perpendicularity to the mounting face
    base_yaw_rad: float = 2.0e-4  # b rz: angular location of axis 1's zero on the base
    flange_shift_mm: float = 0.1  # p_J translation: flange and target (SMR nest) position
    flange_tilt_rad: float = 1.0e-4  # p_J rotation: flange face tilt

    def dh_scale(self) -> np.ndarray:
        """(4,) bounds in Table-2 column order (da, dalpha, dtheta, dd)."""
        return np.array([self.length_mm, self.twist_rad, self.zero_offset_rad, self.length_mm])

    def placement_scale(self, n_joints: int) -> np.ndarray:
        """(J, 6) bounds of the frame placement errors p_1..p_J (x, y, z mm, rx, ry, rz rad)."""
        rows = np.tile([self.frame_shift_mm] * 3 + [self.frame_tilt_rad] * 3, (n_joints, 1))
        rows[-1] = [self.flange_shift_mm] * 3 + [self.flange_tilt_rad] * 3
        return rows

    def base_scale(self) -> np.ndarray:
        """(6,) bounds of the base placement error b."""
        return np.array([self.base_shift_mm] * 3 + [self.base_tilt_rad] * 2 + [self.base_yaw_rad])


REALISTIC = Tolerances()


@dataclass(frozen=True, eq=False)
class WorldErrors:
    """The error part of a world: DH errors (J, 4), base placement (6,), frame placements (J, 6)."""

    dh: np.ndarray
    base: np.ndarray
    placements: np.ndarray


def _dh_only(table: np.ndarray) -> WorldErrors:
    n = table.shape[0]
    return WorldErrors(table, np.zeros(6), np.zeros((n, 6)))


def _table2(n_joints, rng, length_mm, angle_rad) -> WorldErrors:
    if n_joints != TABLE2.shape[0]:
        raise InputError(f"error set 'table2' is for 6 joints, the robot has {n_joints}")
    return _dh_only(TABLE2.copy())


def _zero(n_joints, rng, length_mm, angle_rad) -> WorldErrors:
    return _dh_only(np.zeros((n_joints, 4)))


def _random(n_joints, rng, length_mm, angle_rad) -> WorldErrors:
    if not (np.isfinite(length_mm) and np.isfinite(angle_rad) and length_mm >= 0 and angle_rad >= 0):
        raise InputError("random error magnitudes must be finite and non-negative")
    scale = np.where(LENGTH_COLUMNS, length_mm, angle_rad)
    return _dh_only(rng.uniform(-1.0, 1.0, size=(n_joints, 4)) * scale)


def _realistic(n_joints, rng, length_mm, angle_rad) -> WorldErrors:
    # Draw order is part of the set's definition: DH errors, frame placements, base.
    dh = rng.uniform(-1.0, 1.0, size=(n_joints, 4)) * REALISTIC.dh_scale()
    placements = rng.uniform(-1.0, 1.0, size=(n_joints, 6)) * REALISTIC.placement_scale(n_joints)
    base = rng.uniform(-1.0, 1.0, size=6) * REALISTIC.base_scale()
    return WorldErrors(dh, base, placements)


@dataclass(frozen=True)
class ErrorSet:
    name: str
    build: Callable  # (n_joints, rng, length_mm, angle_rad) -> WorldErrors
    stream: int | None  # SeedSequence tag of its random draws; None: needs no randomness
    dh_only: bool  # True: only DH errors, the world is exactly an error table
    summary: str


ERROR_SETS = {
    e.name: e
    for e in (
        ErrorSet("table2", _table2, None, True, "the seed's Table-2 DH errors"),
        ErrorSet("zero", _zero, None, True, "the nominal arm"),
        ErrorSet("random", _random, ERROR_STREAM, True, "DH errors U[-0.25, 0.25] mm and U[-0.05, 0.05] rad (the seed's)"),
        ErrorSet("realistic", _realistic, REALISTIC_STREAM, False, "machining/assembly tolerances: DH, joint-frame, base and flange errors"),
    )
}
ERROR_SET_NAMES = tuple(ERROR_SETS)


def _errors_of(name, n_joints, rng, seed, length_mm, angle_rad) -> WorldErrors:
    if name not in ERROR_SETS:
        raise InputError(f"unknown error set {name!r}; choose from {', '.join(ERROR_SET_NAMES)}")
    entry = ERROR_SETS[name]
    if entry.stream is not None and rng is None:
        if seed is None:
            raise ValueError(f"the {name} error set needs an explicit rng or seed")
        rng = np.random.default_rng(np.random.SeedSequence([seed, entry.stream]))
    return entry.build(n_joints, rng, length_mm, angle_rad)


def make_world(
    name: str,
    robot: Robot,
    *,
    seed: int | None = None,
    rng: np.random.Generator | None = None,
    length_mm: float = SEED_LENGTH_MM,
    angle_rad: float = SEED_ANGLE_RAD,
) -> World:
    """The actual arm of a named error set on ``robot``.

    Random sets draw from ``rng`` if given, else from the set's own stream of ``seed``
    (``random``: ``error_set_rng(seed)``, ``realistic``: ``realistic_rng(seed)``). ``length_mm`` and
    ``angle_rad`` are the ``random`` set's bounds; the other sets ignore them.
    """
    from .world import World  # imported when a world is built: the option parsers (and `calsim --help`) need none

    errors = _errors_of(name, robot.n_joints, rng, seed, length_mm, angle_rad)
    return World(robot, errors.dh, errors.base, errors.placements)


def make_error_table(
    name: str,
    n_joints: int,
    *,
    rng: np.random.Generator | None = None,
    length_mm: float = SEED_LENGTH_MM,
    angle_rad: float = SEED_ANGLE_RAD,
) -> np.ndarray:
    """(J, 4) error table of a DH-only error set: ``table2``, ``zero`` or ``random``.

    ``random`` draws U[-length_mm, length_mm] for lengths and U[-angle_rad, angle_rad] for angles.
    """
    if name in ERROR_SETS and not ERROR_SETS[name].dh_only:
        tables = ", ".join(n for n, e in ERROR_SETS.items() if e.dh_only)
        raise InputError(f"error set {name!r} has base and joint-frame errors that no DH error table holds; this command takes {tables}")
    if name == "random" and rng is None:
        raise ValueError("the random error set needs an explicit rng")
    return _errors_of(name, n_joints, rng, None, length_mm, angle_rad).dh


def as_table(vector: np.ndarray) -> np.ndarray:
    vector = np.asarray(vector, dtype=float)
    return vector.reshape(-1, 4)

