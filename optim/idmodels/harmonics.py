"""``+harmonics``: the cyclic transmission error of each revolute joint, added to its joint angle.

A harmonic drive or a gear train turns the motor angle into the link angle with a periodic error
whose first two harmonics dominate (eccentricity of the output stage: once per turn; the
ellipticity of a wave generator: twice per turn). Per revolute joint i, with q_i the recorded
joint variable (rad, as the gears see it; not theta_i = offset + sign q_i),

    q_link_i = q_i + a_i sin q_i + b_i cos q_i + c_i sin 2q_i + d_i cos 2q_i

four parameters per revolute joint, rad, named ``h<i>_sin1_rad``, ``h<i>_cos1_rad``,
``h<i>_sin2_rad``, ``h<i>_cos2_rad``. The simulated gear error of sim/joint_effects.py,
A1 sin(q + phi1) + A2 sin(2q + phi2), is this form with a = A1 cos phi1, b = A1 sin phi1,
c = A2 cos phi2, d = A2 sin phi2 (``from_gear_error``).

What the data can and cannot separate (docs/models.md): the basis has no constant term, so a
joint zero offset stays dtheta's alone; but over a small joint range cos q is nearly constant
(b cos q ~ b - b q^2 / 2: b merges with dtheta_i) and sin q nearly q (a gain error, which no
geometric model has, so a stays separable unless the range is tiny). Over +-180 deg the four
functions and the constant are orthogonal. A joint whose rotation does not move the target
(the last joint with the target on its axis) makes all four of its terms unobservable, and a
first joint turns like a base yaw once the base frame is estimated. The identifiability
analysis (QR with column scaling) finds these cases and LM estimates the identifiable basis.

The term is linear in its parameters: ``basis(q)`` (N, J, 4R) is d q_link / d h, so the chain
(chain.py) adds its Jacobian columns as dq . basis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.models.robot import Robot

from .base import joint_angles

FUNCTIONS = ("sin1", "cos1", "sin2", "cos2")  # order of a joint's four coefficients
H_BOUND_RAD = 0.01  # swarm search bound, rad (10 mrad; MAX_GEAR_MRAD of the simulator is 100)


def _revolute(robot: Robot) -> tuple[int, ...]:
    return tuple(i for i in range(robot.n_joints) if not robot.prismatic[i])


@dataclass(frozen=True, eq=False)
class HarmonicTerm:
    """The joint-angle term a sin q + b cos q + c sin 2q + d cos 2q of every revolute joint (rad)."""

    robot: Robot  # the nominal robot (joint count, which joints turn)
    key = "harmonics"
    # what an exporter can write of it: a URDF / MJCF joint maps its angle rigidly (no periodic error)
    exports = frozenset({"toml"})
    refusal = "URDF and MJCF cannot express the joint harmonic (transmission) errors of model {model!r}; they are in the calibrated.toml"

    @property
    def joints(self) -> tuple[int, ...]:
        """0-based revolute joints (a prismatic joint's travel has no cyclic error here)."""
        return _revolute(self.robot)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"h{j + 1}_{f}_rad" for j in self.joints for f in FUNCTIONS)

    @property
    def units(self) -> tuple[str, ...]:
        return ("rad",) * len(self.names)

    def bounds(self, angle_rad=None) -> tuple[np.ndarray, np.ndarray]:
        half = np.full(len(self.names), H_BOUND_RAD)
        return -half, half

    def basis(self, q) -> np.ndarray:
        """(N, J, 4R) d q_link / d h at recorded joint variables q (N, J) rad (or a PoseSet)."""
        q_rad = joint_angles(q)
        n, j = q_rad.shape
        out = np.zeros((n, j, 4 * len(self.joints)))
        for k, i in enumerate(self.joints):
            qi = q_rad[:, i]
            out[:, i, 4 * k : 4 * k + 4] = np.stack([np.sin(qi), np.cos(qi), np.sin(2 * qi), np.cos(2 * qi)], axis=1)
        return out

    def coefficients(self, x_term) -> np.ndarray:
        """(J, 4) a, b, c, d per joint, rad (0 rows for prismatic joints)."""
        out = np.zeros((self.robot.n_joints, 4))
        out[list(self.joints)] = np.asarray(x_term, float).reshape(len(self.joints), 4)
        return out

    def arm_fields(self, x_term) -> dict:
        return {"harmonics_rad": self.coefficients(x_term)}

    def describe(self) -> dict:
        return {
            "form": "q_link_i = q_i + a_i sin q_i + b_i cos q_i + c_i sin 2q_i + d_i cos 2q_i (q_i the recorded joint variable, rad)",
            "joints": [j + 1 for j in self.joints],
            "unit": "rad",
        }


def offset_rad(coefficients, q_rad) -> np.ndarray:
    """(N, J) the harmonic joint error of (J, 4) coefficients at joint variables q_rad (N, J), rad."""
    h = np.asarray(coefficients, float)
    q = np.atleast_2d(np.asarray(q_rad, float))
    return h[:, 0] * np.sin(q) + h[:, 1] * np.cos(q) + h[:, 2] * np.sin(2 * q) + h[:, 3] * np.cos(2 * q)


def from_gear_error(gear) -> np.ndarray:
    """(J, 4) the coefficients equal to a simulated ``GearError`` (sim/joint_effects.py), rad."""
    a1, p1, a2, p2 = (np.asarray(f, float) for f in (gear.amplitude_1x_mrad, gear.phase_1x_deg, gear.amplitude_2x_mrad, gear.phase_2x_deg))
    p1, p2 = np.radians(p1), np.radians(p2)
    return 1e-3 * np.stack([a1 * np.cos(p1), a1 * np.sin(p1), a2 * np.cos(p2), a2 * np.sin(p2)], axis=1)
