"""Non-geometric joint effects: encoder quantisation, backlash, gear cyclic errors and (through ``compliance``) sag.

The 24-parameter DH model maps recorded joint angles to positions. A real arm breaks that map in
ways no DH table can absorb, because they depend on the configuration or on the path:

- encoder quantisation: the controller reports the motor-side angle on a grid of step s, so the
  recorded angle is within s/2 of where the joint is;
- backlash (lost motion) of width b: the link side trails the motor side by b/2 against the
  direction the joint last moved in (the poses are visited in dataset order, starting from
  q = 0; a joint that does not move keeps its previous direction);
- gear (transmission) cyclic error: a harmonic drive or gear train transmits the motor angle
  with a periodic error; its 1x and 2x components in the joint angle (eccentricity of the
  output stage, ellipticity of a wave generator) are ``gear_error`` (``GearError``):
  delta_i(q) = A1_i sin(q_i + phi1_i) + A2_i sin(2 q_i + phi2_i), rad;
- joint compliance: the link side sags under gravity and payload (``compliance.SagSolver``).

Chain, per joint: motor angle q_m (the sampled pose) -> recorded = s * round(q_m / s);
link, unloaded = q_m - dir * b / 2 + delta(q_m); link = static equilibrium of the elastic arm
around it. No identification model has a term for the gear error (docs/world.md): it exists
to test that the misfit test (optim/misfit.py) notices what a model cannot express.
The dataset records ``recorded``; the tracker measures the arm at ``link``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.robot import Robot
from calsim.models.world import World, as_world

from .compliance import Compliance, SagSolver


def quantise(q_deg: np.ndarray, step_deg: float) -> np.ndarray:
    """(N, J) angles on the encoder grid of ``step_deg``; step 0 leaves them unchanged."""
    q_deg = np.asarray(q_deg, float)
    if step_deg == 0:
        return q_deg.copy()
    return np.round(q_deg / step_deg) * step_deg


def approach_directions(q_deg: np.ndarray, home_deg: np.ndarray | None = None) -> np.ndarray:
    """(N, J) +1 / -1: the sign of each joint's last move when the poses are visited in order."""
    q_deg = np.atleast_2d(np.asarray(q_deg, float))
    previous = np.zeros(q_deg.shape[1]) if home_deg is None else np.asarray(home_deg, float)
    direction = np.ones(q_deg.shape[1])
    out = np.empty_like(q_deg)
    for k, row in enumerate(q_deg):
        move = np.sign(row - previous)
        direction = np.where(move != 0, move, direction)
        out[k] = direction
        previous = row
    return out


def apply_backlash(q_deg: np.ndarray, backlash_deg: float) -> np.ndarray:
    """(N, J) link-side angles: the motor-side angles less half the dead band along the approach."""
    q_deg = np.atleast_2d(np.asarray(q_deg, float))
    if backlash_deg == 0:
        return q_deg.copy()
    return q_deg - approach_directions(q_deg) * (0.5 * backlash_deg)


@dataclass(frozen=True)
class GearError:
    """Cyclic transmission error per joint: delta(q) = A1 sin(q + phi1) + A2 sin(2 q + phi2), rad.

    Each field is a (J,) tuple; amplitudes in mrad, phases in degrees (docs/world.md). The joint
    angle q is the motor-side joint variable in rad (the sampled pose), as the gears see it.
    """

    amplitude_1x_mrad: tuple[float, ...]
    phase_1x_deg: tuple[float, ...]
    amplitude_2x_mrad: tuple[float, ...]
    phase_2x_deg: tuple[float, ...]

    def __post_init__(self):
        fields = (self.amplitude_1x_mrad, self.phase_1x_deg, self.amplitude_2x_mrad, self.phase_2x_deg)
        n = len(self.amplitude_1x_mrad)
        if any(len(f) != n for f in fields) or not all(math.isfinite(v) for f in fields for v in f):
            raise InputError("gear error: amplitudes and phases must be finite numbers, one of each per joint")
        if any(abs(a) > MAX_GEAR_MRAD for a in (*self.amplitude_1x_mrad, *self.amplitude_2x_mrad)):
            raise InputError(f"gear error amplitudes must be at most {MAX_GEAR_MRAD:g} mrad (a transmission error above that is no gear's)")

    @classmethod
    def parse(cls, text: str, n_joints: int) -> GearError:
        """``J:A1[:P1[:A2[:P2]]]`` entries separated by commas, e.g. ``2:0.05,3:0.05`` (0.05 mrad sin q on joints 2, 3).

        J: 1-based joint; A1, A2 mrad; P1, P2 degrees; what is left out is 0.
        """
        values = np.zeros((4, n_joints))
        seen = set()
        for entry in (e.strip() for e in str(text).split(",")):
            parts = entry.split(":")
            try:
                joint, numbers = int(parts[0]), [float(v) for v in parts[1:]]
            except ValueError:
                joint, numbers = 0, []
            if not 1 <= joint <= n_joints or not 1 <= len(numbers) <= 4 or joint in seen:
                raise InputError(
                    f"--gear-error entries are JOINT:A1_MRAD[:PHASE1_DEG[:A2_MRAD[:PHASE2_DEG]]] separated by commas, "
                    f"each joint (1..{n_joints}) once, got {text!r}"
                )
            seen.add(joint)
            values[: len(numbers), joint - 1] = numbers
        return cls(*(tuple(float(v) for v in row) for row in values))

    def offset_rad(self, q_rad: np.ndarray) -> np.ndarray:
        """(N, J) delta(q), rad, at joint angles q_rad (N, J)."""
        q = np.atleast_2d(np.asarray(q_rad, float))
        a1, p1, a2, p2 = (np.asarray(f, float) for f in (self.amplitude_1x_mrad, self.phase_1x_deg, self.amplitude_2x_mrad, self.phase_2x_deg))
        return 1e-3 * (a1 * np.sin(q + np.radians(p1)) + a2 * np.sin(2.0 * q + np.radians(p2)))

    def describe(self) -> dict:
        return {
            "form": "delta_i(q) = A1_i sin(q_i + phi1_i) + A2_i sin(2 q_i + phi2_i), added to the link-side angle",
            "amplitude_1x_mrad": list(self.amplitude_1x_mrad),
            "phase_1x_deg": list(self.phase_1x_deg),
            "amplitude_2x_mrad": list(self.amplitude_2x_mrad),
            "phase_2x_deg": list(self.phase_2x_deg),
        }


MAX_GEAR_MRAD = 100.0  # 0.1 rad of transmission error describes no gear


@dataclass(frozen=True)
class JointEffects:
    """The non-geometric effects of one simulated arm; all off by default."""

    encoder_step_deg: float = 0.0  # encoder resolution of the recorded angles, 0: exact
    backlash_deg: float = 0.0  # dead band of every joint's transmission, 0: none
    compliance: Compliance | None = None  # joint springs, masses and payload; None: rigid
    gear_error: GearError | None = None  # cyclic transmission error; None: none

    def __post_init__(self):
        for name in ("encoder_step_deg", "backlash_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"{name} must be a finite number >= 0, got {value}")

    @property
    def active(self) -> bool:
        return self.encoder_step_deg > 0 or self.backlash_deg > 0 or self.compliance is not None or self.gear_error is not None

    def realise(
        self, actual: Robot | World, error_table: np.ndarray | None, q_motor_deg: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Recorded angles (N, J) degrees and link-side angles (N, J) rad for motor angles (N, J) degrees.

        actual: the World (error_table None), or a nominal Robot with an error table.
        """
        q_motor_deg = np.atleast_2d(np.asarray(q_motor_deg, float))
        if as_world(actual, error_table).robot.has_prismatic:
            raise InputError("joint effects (encoder steps, backlash, compliance) model revolute joints; this robot has a prismatic joint")
        recorded = quantise(q_motor_deg, self.encoder_step_deg)
        link = np.radians(apply_backlash(q_motor_deg, self.backlash_deg))
        if self.gear_error is not None:
            link = link + self.gear_error.offset_rad(np.radians(q_motor_deg))
        if self.compliance is not None:
            link = SagSolver(as_world(actual, error_table), compliance=self.compliance).equilibrium(link)
        return recorded, link

    def describe(self) -> dict:
        out = {
            "encoder_step_deg": self.encoder_step_deg,
            "backlash_deg": self.backlash_deg,
            "compliance": None if self.compliance is None else self.compliance.describe(),
        }
        if self.gear_error is not None:  # only then: sidecars of the other effects keep their keys
            out["gear_error"] = self.gear_error.describe()
        return out
