"""The measuring world: the actual arm, described by its own geometric errors, not by any model.

An identification model (the 24 DH errors, Hayati's beta, 6-D joint frames, ...) is what an
identifier fits; the world is what MuJoCo simulates, and it may hold errors no model expresses.
The actual target position at joint variables q is (docs/world.md):

    target(q) = B · E(b) · prod_{i=1..J} [ DH_i(nominal_i + ddh_i, q_i) · E(p_i) ] · [tool; 1]

    DH_i(a, alpha, theta_off, d; q) = Rz(theta_off + s_i q) Tz(d) Tx(a) Rx(alpha)   (standard DH)
    E(p) = Trans(p[0:3] mm) · Rz(p[5]) Ry(p[4]) Rx(p[3])                            (p[3:6] rad)

- B: the robot's nominal base, DH frame 0 in the robot base frame (``Robot.base``; the identity
  for DH files without [base], a URDF chain's base placement otherwise);
- b (6,): placement error of DH frame 0 (the mounting of axis 1), in the nominal DH frame 0;
- a prismatic joint's DH_i slides d by s_i q_i (mm) instead of turning theta;
- p_i (6,): placement error of DH frame i, so p_1..p_{J-1} shift and tilt the following joint
  axis (tilts between nominally parallel axes included) and p_J is the flange / target error;
- ddh (J, 4): DH errors in the seed's Table-2 column order (da mm, dalpha rad, dtheta rad, dd mm).

With b = 0 and p = 0 the world is "nominal DH table + error table", the seed's case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.files.exceptions import InputError
from .robot import Robot
from .transforms import placement, rotation_angles

CONVENTION = "E(b) prod_i [DH_i(nominal_i + dh_errors_i, q_i) E(p_i)] tool; E(p) = Trans(p[:3] mm) Rz(p5) Ry(p4) Rx(p3)"


def _frozen(values, shape: tuple[int, ...], what: str) -> np.ndarray:
    array = np.array(values, dtype=float)  # a private copy
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise InputError(f"world: {what} must be {' x '.join(map(str, shape))} finite numbers")
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class World:
    """The actual arm: a nominal robot plus DH errors, a base placement and per-frame placements."""

    robot: Robot  # nominal description: DH table, joint signs and ranges, tool (target in the flange)
    dh_errors: np.ndarray  # (J, 4) da mm, dalpha rad, dtheta rad, dd mm
    base: np.ndarray  # (6,) placement error of DH frame 0: x, y, z mm, rx, ry, rz rad
    placements: np.ndarray  # (J, 6) placement error of DH frame i (row i-1), same units

    def __post_init__(self):
        if self.robot.calibration is not None:
            raise InputError(f"robot {self.robot.name} carries a [calibration] table the simulated world does not read; simulate from the nominal robot")
        j = self.robot.n_joints
        object.__setattr__(self, "dh_errors", _frozen(self.dh_errors, (j, 4), "dh_errors"))
        object.__setattr__(self, "base", _frozen(self.base, (6,), "base"))
        object.__setattr__(self, "placements", _frozen(self.placements, (j, 6), "placements"))

    @classmethod
    def from_error_table(cls, robot: Robot, table: np.ndarray | None = None) -> World:
        """The seed's kind of world: nominal DH + an error table (J, 4); no placement errors."""
        table = np.zeros((robot.n_joints, 4)) if table is None else np.asarray(table, dtype=float).reshape(-1, 4)
        return cls(robot, table, np.zeros(6), np.zeros((robot.n_joints, 6)))

    @property
    def n_joints(self) -> int:
        return self.robot.n_joints

    @property
    def is_dh_only(self) -> bool:
        """True when only DH errors are present: the world is exactly a DH table (an error table)."""
        return not (self.base.any() or self.placements.any())

    def frames(self, q_rad: np.ndarray) -> np.ndarray:
        """(N, J+1, 4, 4) actual DH frames 0..J in the robot base frame at q_rad (N, J), mm.

        Frame 0 is B · E(b); frame i = frame i-1 · DH_i(q_i) · E(p_i).
        """
        from .kinematics import dh_transforms  # here: kinematics imports numba, which CLI start-up must not pay for

        q = np.atleast_2d(np.asarray(q_rad, dtype=float))
        links = dh_transforms(self.robot, self.dh_errors.reshape(-1), q) @ placement(self.placements)
        out = np.empty((q.shape[0], self.n_joints + 1, 4, 4))
        out[:, 0] = self.robot.base @ placement(self.base) if self.robot.has_base else placement(self.base)  # B · E(b): in the nominal DH frame 0
        for i in range(self.n_joints):
            out[:, i + 1] = out[:, i] @ links[:, i]
        return out

    def target_positions(self, q_rad: np.ndarray) -> np.ndarray:
        """(N, 3) actual target positions in the robot base frame, mm, at q_rad (N, J)."""
        flange = self.frames(q_rad)[:, -1]
        return flange[:, :3, :3] @ self.robot.tool + flange[:, :3, 3]

    def placements_only(self) -> World:
        """The same arm with its DH errors moved into the placements (dh_errors = 0).

        Exact, because Rz and Tz commute with the joint rotation and Tx with Rx:
        DH_i(nominal + d) = Rz(dtheta) Tz(dd) · DH_i(nominal) · Tx(da) Rx(dalpha). The left factor
        joins the placement before link i (b for i = 1), the right one the placement after it.
        The targets and the joint axes (as lines) are the same; frame i-1 of the result differs
        from this world's by Rz(dtheta_i) Tz(dd_i), a turn about and a shift along its own z axis.
        (b, p_1, ..., p_J) of the result is the parameter vector of a pure joint-frames description.
        """
        da, dalpha, dtheta, dd = self.dh_errors.T
        before = [placement(self.base)] + [placement(p) for p in self.placements]  # E(p_0 = b), ..., E(p_J)
        for i in range(self.n_joints):
            before[i] = before[i] @ placement([0.0, 0.0, dd[i], 0.0, 0.0, dtheta[i]])
            before[i + 1] = placement([da[i], 0.0, 0.0, dalpha[i], 0.0, 0.0]) @ before[i + 1]
        p = np.array([np.concatenate([m[:3, 3], rotation_angles(m[:3, :3])]) for m in before])
        return World(self.robot, np.zeros((self.n_joints, 4)), p[0], p[1:])

    def describe(self) -> dict:
        """JSON-able description (the sidecar's ``true_world``); floats round-trip exactly through json."""
        return {
            "convention": CONVENTION,
            "robot": self.robot.name,
            "dh_errors": self.dh_errors.tolist(),
            "base": self.base.tolist(),
            "placements": self.placements.tolist(),
        }

    @classmethod
    def from_description(cls, robot: Robot, doc) -> World:
        """Inverse of ``describe`` for this nominal robot; bad content is an InputError."""
        if not isinstance(doc, dict):
            raise InputError("true_world must be a JSON object with dh_errors, base and placements")
        missing = [k for k in ("dh_errors", "base", "placements") if k not in doc]
        if missing:
            raise InputError(f"true_world: missing {', '.join(missing)}")
        try:
            return cls(robot, doc["dh_errors"], doc["base"], doc["placements"])
        except (TypeError, ValueError):
            raise InputError(f"true_world does not describe a {robot.n_joints}-joint arm") from None


def as_world(actual: Robot | World, error_table: np.ndarray | None = None) -> World:
    """A World from either a World, or a nominal Robot plus an optional error table (the old form)."""
    if isinstance(actual, World):
        if error_table is not None:
            raise ValueError("give either a World or a Robot with an error table, not a World and a table")
        return actual
    return World.from_error_table(actual, error_table)
