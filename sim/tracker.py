"""The virtual laser tracker: MuJoCo's kinematics of the actual (perturbed) arm, seen from a tracker.

The MuJoCo world holds the actual robot (a ``World``: nominal DH + its errors) and a tracker body. A
measurement is the target site's position read in the tracker body's frame, plus tracker noise
in that frame, then expressed in the robot base frame through the tracker placement, which the
user is assumed to know (as after a base-frame registration).

On a real cell that registration is itself uncertain: ``assumed_placement`` is the placement
the points are reported through, while the tracker body sits at ``placement`` (the truth). The
reported points are then the true ones moved by the rigid map ``registration_error(placement,
assumed)``, which base-frame identification (optim/frames.py) has to recover.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.mjcf import MM, TARGET_SITE, TRACKER_BODY, add_tracker, build_spec, qpos
from calsim.models.robot import Robot
from calsim.models.transforms import rotation, rotation_angles
from calsim.models.world import World, as_world

from .noise import IsotropicNoise, NoiseModel, sample_noise

def _rpy_matrix(rpy_deg) -> np.ndarray:
    """Rotation Rz(yaw) Ry(pitch) Rx(roll) from (roll, pitch, yaw) in degrees."""
    return rotation(np.deg2rad(rpy_deg))


@dataclass(frozen=True)
class TrackerPlacement:
    """Tracker frame in the robot base frame: position (mm) and roll/pitch/yaw (deg)."""

    position_mm: tuple[float, float, float] = (2500.0, 1500.0, 500.0)  # about 2.9 m from the base
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, -149.0)  # x axis pointing back at the robot

    @property
    def rotation(self) -> np.ndarray:
        return _rpy_matrix(self.rpy_deg)

    def to_tracker(self, points_base_mm: np.ndarray) -> np.ndarray:
        return (np.asarray(points_base_mm) - np.array(self.position_mm)) @ self.rotation

    def to_base(self, points_tracker_mm: np.ndarray) -> np.ndarray:
        return np.asarray(points_tracker_mm) @ self.rotation.T + np.array(self.position_mm)

    def describe(self) -> dict:
        return {"position_mm": list(self.position_mm), "rpy_deg": list(self.rpy_deg)}


def _matrix_rpy_deg(rot: np.ndarray) -> tuple[float, float, float]:
    """Inverse of ``_rpy_matrix`` (away from pitch +-90 deg)."""
    return tuple(float(v) for v in np.degrees(rotation_angles(rot)))


def perturbed_placement(
    placement: TrackerPlacement, *, angle_deg: float, offset_mm: float, rng: np.random.Generator
) -> TrackerPlacement:
    """The placement turned by ``angle_deg`` about a random axis through the tracker and moved by
    ``offset_mm`` in a random direction: a true placement for a given assumed one."""
    axis, shift = rng.standard_normal(3), rng.standard_normal(3)
    axis, shift = axis / np.linalg.norm(axis), shift / np.linalg.norm(shift)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.radians(angle_deg)
    turn = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k  # Rodrigues
    position = np.array(placement.position_mm) + offset_mm * shift
    return TrackerPlacement(tuple(float(v) for v in position), _matrix_rpy_deg(turn @ placement.rotation))


def registration_error(true: TrackerPlacement, assumed: TrackerPlacement) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,) mm): points reported through ``assumed`` are R p + t for true base-frame p."""
    rot = assumed.rotation @ true.rotation.T
    return rot, np.array(assumed.position_mm) - rot @ np.array(true.position_mm)


class VirtualTracker:
    """MuJoCo world of the actual arm plus a tracker; measures the target at joint configurations."""

    def __init__(
        self,
        actual: Robot | World,
        error_table: np.ndarray | None = None,
        *,
        placement: TrackerPlacement = TrackerPlacement(),
        noise: NoiseModel = IsotropicNoise(0.0),
        assumed_placement: TrackerPlacement | None = None,
    ):
        """actual: the World measured, or a nominal Robot with an error table (a DH-only world);
        placement: where the tracker really is; assumed_placement: the placement measurements are
        reported through (default: the true one, a perfect registration)."""
        self.world = as_world(actual, error_table)
        self.robot = self.world.robot
        self.placement = placement
        self.assumed_placement = placement if assumed_placement is None else assumed_placement
        self.noise = noise
        spec = build_spec(self.world)
        add_tracker(spec, placement.position_mm, placement.rotation)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._site = self.model.site(TARGET_SITE).id
        self._tracker = self.model.body(TRACKER_BODY).id

    def _set(self, q_row: np.ndarray) -> None:
        self.data.qpos[: self.robot.n_joints] = qpos(self.robot, q_row)
        mujoco.mj_kinematics(self.model, self.data)

    def target_in_tracker(self, q: np.ndarray) -> np.ndarray:
        """(N, 3) noise-free target positions in the tracker frame, mm, for q (N, J) rad."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.empty((len(q), 3))
        for k, q_row in enumerate(q):
            self._set(q_row)
            rot = self.data.xmat[self._tracker].reshape(3, 3)
            out[k] = rot.T @ (self.data.site_xpos[self._site] - self.data.xpos[self._tracker])
        return out / MM

    def true_positions(self, q: np.ndarray) -> np.ndarray:
        """(N, 3) noise-free target positions in the robot base frame, mm (MuJoCo's world)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.empty((len(q), 3))
        for k, q_row in enumerate(q):
            self._set(q_row)
            out[k] = self.data.site_xpos[self._site]
        return out / MM

    def target_frames(self, q: np.ndarray) -> np.ndarray:
        """(N, 3, 3) noise-free orientations of the target site, reported through the assumed placement
        (robot base frame <- site), for q (N, J) rad: what a 6-DoF probe on the flange reads."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.empty((len(q), 3, 3))
        for k, q_row in enumerate(q):
            self._set(q_row)
            out[k] = self.data.site_xmat[self._site].reshape(3, 3)
        return self.assumed_placement.rotation @ self.placement.rotation.T @ out

    def measure(self, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(N, 3) measured target positions in the robot base frame (through the assumed placement), mm,
        noise included."""
        local = self.target_in_tracker(q)
        return self.assumed_placement.to_base(local + sample_noise(self.noise, local, rng))

    def in_collision(self, q_row: np.ndarray) -> bool:
        """True if the arm touches itself or the floor at this configuration."""
        self.data.qpos[: self.robot.n_joints] = qpos(self.robot, q_row)
        mujoco.mj_fwdPosition(self.model, self.data)
        return self.data.ncon > 0


def joint_margin(robot: Robot, margin_deg: float):
    """The margin inside each joint's range: rad (a scalar) for all-revolute robots; (J,) with
    ``margin_deg`` read as mm for prismatic joints."""
    if not robot.has_prismatic:
        return np.radians(margin_deg)
    return np.where(robot.prismatic, float(margin_deg), np.radians(margin_deg))


def check_margin(robot: Robot, margin_rad) -> None:
    span = robot.limits[:, 1] - robot.limits[:, 0]
    if not np.all(np.isfinite(margin_rad)) or np.any(np.asarray(margin_rad) < 0) or np.any(2 * margin_rad >= span):
        raise InputError(f"joint margin {np.degrees(margin_rad):g} deg leaves no room inside some joint range")
