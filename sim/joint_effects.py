"""Non-geometric joint effects: encoder quantisation, backlash, and (through ``compliance``) sag.

The 24-parameter DH model maps recorded joint angles to positions. A real arm breaks that map in
ways no DH table can absorb, because they depend on the configuration or on the path:

- encoder quantisation: the controller reports the motor-side angle on a grid of step s, so the
  recorded angle is within s/2 of where the joint is;
- backlash (lost motion) of width b: the link side trails the motor side by b/2 against the
  direction the joint last moved in (the poses are visited in dataset order, starting from
  q = 0; a joint that does not move keeps its previous direction);
- joint compliance: the link side sags under gravity and payload (``compliance.SagSolver``).

Chain, per joint: motor angle q_m (the sampled pose) -> recorded = s * round(q_m / s);
link, unloaded = q_m - dir * b / 2; link = static equilibrium of the elastic arm around it.
The dataset records ``recorded``; the tracker measures the arm at ``link``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from calsim.models.exceptions import InputError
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
class JointEffects:
    """The non-geometric effects of one simulated arm; all off by default."""

    encoder_step_deg: float = 0.0  # encoder resolution of the recorded angles, 0: exact
    backlash_deg: float = 0.0  # dead band of every joint's transmission, 0: none
    compliance: Compliance | None = None  # joint springs, masses and payload; None: rigid

    def __post_init__(self):
        for name in ("encoder_step_deg", "backlash_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"{name} must be a finite number >= 0, got {value}")

    @property
    def active(self) -> bool:
        return self.encoder_step_deg > 0 or self.backlash_deg > 0 or self.compliance is not None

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
        if self.compliance is not None:
            link = SagSolver(as_world(actual, error_table), compliance=self.compliance).equilibrium(link)
        return recorded, link

    def describe(self) -> dict:
        return {
            "encoder_step_deg": self.encoder_step_deg,
            "backlash_deg": self.backlash_deg,
            "compliance": None if self.compliance is None else self.compliance.describe(),
        }
