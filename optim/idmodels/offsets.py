"""``offsets``: joint zero offsets only, the industry's most common calibration.

x = (dq_1, ..., dq_J): for a revolute joint the error of its zero, dtheta_i (rad), for a
prismatic joint (``Robot.prismatic``) the error of its zero along the slide, dd_i (mm). They are
the ``dh`` model's dtheta_i / dd_i columns with every other DH error held at zero, named as
there (``dtheta1``, ..., ``dd<i>`` for a slide), so ``--fix`` / ``--free`` patterns mean the same
on both models. Kinematics, frames and the Jacobian are the ``dh`` model's (models/kinematics.py)
at the expanded 4J vector; the Jacobian is the dh Jacobian's chosen columns. Several targets per
pose work as with ``dh``. The error table of a result is the dh table with only those entries
set, so a calibrated robot file can be written (docs/models.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM
from calsim.models.robot import Robot

from .base import ModelBase, symmetric_bounds
from .dh import DHModel

DTHETA, DD = 2, 3  # columns of a joint's (da, dalpha, dtheta, dd) in the dh vector


@dataclass(frozen=True, eq=False)
class OffsetsModel(ModelBase):
    robot: Robot
    name: str = "offsets"
    summary: str = "joint zero offsets only: dtheta (rad) per revolute joint, dd (mm) per prismatic joint, J parameters"

    @cached_property
    def _dh(self) -> DHModel:
        return DHModel(self.robot)

    @cached_property
    def columns(self) -> np.ndarray:
        """(J,) index of each parameter in the dh model's 4J vector."""
        slides = np.asarray(self.robot.prismatic, bool)
        return 4 * np.arange(self.robot.n_joints) + np.where(slides, DD, DTHETA)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"{'dd' if s else 'dtheta'}{i + 1}" for i, s in enumerate(np.asarray(self.robot.prismatic, bool)))

    @property
    def length_mask(self) -> np.ndarray:
        return np.asarray(self.robot.prismatic, bool).copy()

    @property
    def units(self) -> tuple[str, ...]:
        return tuple("mm" if m else "rad" for m in self.length_mask)

    def default_bounds(self, length_mm=None, angle_rad=None):
        """The seed's box on these entries: +-0.25 mm, +-0.05 rad."""
        return symmetric_bounds(self.length_mask, SEED_LENGTH_MM if length_mm is None else length_mm, SEED_ANGLE_RAD if angle_rad is None else angle_rad)

    def expand(self, x) -> np.ndarray:
        """(..., J) offsets -> (..., 4J) dh error vectors, zero elsewhere."""
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape[:-1] + (self.robot.n_params,))
        out[..., self.columns] = x
        return out

    def positions(self, x, q, tool=None):
        return self._dh.positions(self.expand(x), q, tool)

    def fitness(self, x, poses, measured):
        return self._dh.fitness(self.expand(x), poses, measured)

    def frames(self, x, q):
        return self._dh.frames(self.expand(x), q)

    def joint_axes(self, x, q):
        return self._dh.joint_axes(self.expand(x), q)

    def jacobian(self, x, q, tool=None):
        return self._dh.jacobian(self.expand(np.asarray(x, float).reshape(-1)), q, tool)[..., self.columns]

    def jacobians(self, x, q, tool=None) -> tuple[np.ndarray, np.ndarray]:
        """The parameter and joint Jacobians from one pass over the frames (``DHModel.jacobians``): +compliance asks both."""
        param, joint = self._dh.jacobians(self.expand(np.asarray(x, float).reshape(-1)), q, tool)
        return param[..., self.columns], joint

    def error_table(self, x):
        return self.expand(np.asarray(x, dtype=float).reshape(-1)[: self.robot.n_joints]).reshape(-1, 4)

    def world_terms(self, x) -> dict:
        """The dh table with only the zero offsets set; no base or placement terms (optim/idmodels/base.py)."""
        return {"dh_errors": self.error_table(x), "base": np.zeros(6), "placements": np.zeros((self.robot.n_joints, 6))}
