"""The identification problem: a nominal robot and a dataset, nothing from the simulator.

Parameters are error vectors (P = 4J, DESIGN.md order). An identifier searches only the free
ones (``free`` mask) inside box bounds; ``full`` puts a free-parameter batch back into the
P-vector. Every objective is vectorised over batches of shape (K, F).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM, length_mask, param_names
from calsim.models.exceptions import InputError
from calsim.models.robot import Robot


def default_bounds(n_joints: int, length_mm: float = SEED_LENGTH_MM, angle_rad: float = SEED_ANGLE_RAD):
    """The seed's search box: +-0.25 mm on lengths, +-0.05 rad on angles. Returns (lower, upper), (4J,)."""
    half = np.where(length_mask(n_joints), length_mm, angle_rad)
    return -half, half


@dataclass(frozen=True, eq=False)
class Problem:
    robot: Robot  # nominal robot, including the tool offset
    poses: kinematics.PoseSet
    measured: np.ndarray  # (N, 3) measured target positions, mm
    free: np.ndarray  # (P,) bool, parameters the identifier may change
    lower: np.ndarray  # (P,) search bounds
    upper: np.ndarray

    @classmethod
    def from_dataset(cls, robot: Robot, dataset: Dataset, *, bounds=None, free=None) -> Problem:
        if dataset.n_joints != robot.n_joints:
            raise InputError(f"dataset has {dataset.n_joints} joints, robot {robot.name} has {robot.n_joints}")
        lower, upper = default_bounds(robot.n_joints) if bounds is None else (np.asarray(b, float) for b in bounds)
        free = np.ones(robot.n_params, bool) if free is None else np.asarray(free, bool)
        if not np.all(lower <= 0) or not np.all(upper >= 0) or not np.all(lower < upper):
            raise InputError("search bounds must contain zero (the nominal robot) and have lower < upper")
        return cls(robot, kinematics.prepare_poses(robot, dataset.q), np.asarray(dataset.points_mm, float), free, lower, upper)

    @property
    def n_params(self) -> int:
        return self.robot.n_params

    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    @property
    def names(self) -> list[str]:
        return param_names(self.robot.n_joints)

    @property
    def n_poses(self) -> int:
        return self.poses.n

    @property
    def free_lower(self) -> np.ndarray:
        return self.lower[self.free]

    @property
    def free_upper(self) -> np.ndarray:
        return self.upper[self.free]

    def full(self, x_free: np.ndarray) -> np.ndarray:
        """(..., F) free parameters -> (..., P) error vectors, zeros elsewhere."""
        x_free = np.asarray(x_free, dtype=float)
        out = np.zeros(x_free.shape[:-1] + (self.n_params,))
        out[..., self.free] = x_free
        return out

    def fitness(self, x_free: np.ndarray) -> np.ndarray:
        """Seed eq. (1), mm: (K, F) -> (K,), or (F,) -> float."""
        return kinematics.distance_sum(self.robot, self.full(x_free), self.poses, self.measured)

    def sum_squares(self, x_free: np.ndarray) -> np.ndarray:
        """Sum of squared position errors, mm^2: (K, F) -> (K,)."""
        return kinematics.squared_sum(self.robot, self.full(x_free), self.poses, self.measured)

    def residuals(self, x_full: np.ndarray) -> np.ndarray:
        """(3N,) predicted minus measured, mm, for one full error vector."""
        return (kinematics.positions(self.robot, x_full, self.poses) - self.measured).reshape(-1)

    def jacobian(self, x_full: np.ndarray) -> np.ndarray:
        """(3N, P) d residuals / d error vector."""
        return kinematics.jacobian(self.robot, x_full, self.poses.q).reshape(-1, self.n_params)

    def position_errors(self, x_full: np.ndarray) -> np.ndarray:
        """(N,) |predicted - measured| per pose, mm."""
        return np.linalg.norm(self.residuals(x_full).reshape(-1, 3), axis=1)
