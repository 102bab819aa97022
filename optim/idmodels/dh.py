"""The DH models: the seed's 24 errors (``dh``) and DH with Hayati's beta (``dh-hayati``).

``dh``: x = (da_i mm, dalpha_i rad, dtheta_i rad, dd_i mm) for i = 1..J, joint-major, names
da1, dalpha1, dtheta1, dd1, ... (docs/design.md). Its kinematics are models/kinematics.py's
compiled kernels, called exactly as before the registry existed, so results stay bit-identical.

``dh-hayati``: where two consecutive joint axes are nominally parallel (link i with
|sin alpha_i| < PARALLEL_TOL, 1 <= i < J; on the KR10 link 2: axes 2 and 3), the common normal
of standard DH is ill-defined and a small tilt of axis i+1 towards or away from axis i needs a
huge change of d_i (the d-offset jumps along the axis). Hayati & Mirmirani (1985) replace d_i
for such a link by a rotation beta_i about the y axis; in the form used by Mooring, Roth &
Driels (1991, Fundamentals of Manipulator Calibration) the link transform becomes

    T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) Ry(beta_i)

with d_i held at its nominal value (not identified) and beta_i (nominal 0) identified in its
place: parameters (da_i, dalpha_i, dtheta_i, dbeta_i), named ``dbeta<i>``. At x = 0 the model is
the nominal DH arm, so it nests ``dh`` at the nominal point; Ry acts last, about y_i through o_i,
which is the tilt of axis i+1 about the common normal's perpendicular that standard DH cannot
express. Other links keep their four DH errors. Standard-DH robot files only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calsim.models import kinematics
from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM, param_names
from calsim.models.error_sets import length_mask as dh_length_mask
from calsim.files.exceptions import InputError
from calsim.models.robot import Robot

from .base import ModelBase, batch, joint_angles, screw_columns, single, symmetric_bounds

PARALLEL_TOL = 1e-6  # |sin alpha_i| below this: axes i and i+1 are nominally parallel


@dataclass(frozen=True, eq=False)
class DHModel(ModelBase):
    """The seed's 4J DH errors; today's behaviour, order and names."""

    robot: Robot
    name: str = "dh"
    summary: str = "standard (or the robot file's modified) DH errors (da, dalpha, dtheta, dd) per joint: the seed's 24"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(param_names(self.robot.n_joints))

    @property
    def length_mask(self) -> np.ndarray:
        return dh_length_mask(self.robot.n_joints)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple("mm" if m else "rad" for m in self.length_mask)

    def default_bounds(self, length_mm=None, angle_rad=None):
        """The seed's box: +-0.25 mm, +-0.05 rad (optim.problem.default_bounds)."""
        return symmetric_bounds(self.length_mask, SEED_LENGTH_MM if length_mm is None else length_mm, SEED_ANGLE_RAD if angle_rad is None else angle_rad)

    def positions(self, x, q, tool=None):
        if isinstance(q, kinematics.PoseSet) or np.ndim(q) == 2:
            return kinematics.positions(self.robot, x, q, tool=tool)  # the compiled kernel (standard DH)
        x, one = batch(x)
        return single(kinematics.walk_positions(self.robot, x, q, tool), one)

    def fitness(self, x, poses, measured):
        if isinstance(poses, kinematics.PoseSet):
            return kinematics.distance_sum(self.robot, x, poses, measured)
        return super().fitness(x, poses, measured)

    def jacobians(self, x, q, tool=None) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3, 4J) parameter and (N, 3, J) joint Jacobians from one pass over the frames (the +compliance
        models ask both at every LM iteration): the numbers of ``jacobian`` and ``joint_jacobian`` apart."""
        f = self.frames(x, q)
        param = kinematics.jacobian(self.robot, x, q if isinstance(q, kinematics.PoseSet) else joint_angles(q), tool, frames_=f)
        return param, joint_columns(self.robot, f, tool)

    def frames(self, x, q):
        return kinematics.frames(self.robot, x, joint_angles(q))

    def joint_axes(self, x, q):
        return kinematics.joint_axes(self.robot, self.frames(x, q))

    def jacobian(self, x, q, tool=None):
        # a PoseSet goes through whole: several-target rows carry their own target shifts
        return kinematics.jacobian(self.robot, x, q if isinstance(q, kinematics.PoseSet) else joint_angles(q), tool)

    def error_table(self, x):
        return np.asarray(x, dtype=float).reshape(-1)[: self.robot.n_params].reshape(-1, 4)

    def world_terms(self, x) -> dict:
        j = self.robot.n_joints
        return {"dh_errors": self.error_table(x).copy(), "base": np.zeros(6), "placements": np.zeros((j, 6))}


def joint_columns(robot: Robot, f: np.ndarray, tool=None) -> np.ndarray:
    """``ModelBase.joint_jacobian`` of a DH-chain model from its frames f (N, J+1, 4, 4): (N, 3, J), same arithmetic."""
    tool = robot.tool if tool is None else np.asarray(tool, dtype=float)
    target = f[:, -1, :3, :3] @ tool + f[:, -1, :3, 3]  # ModelBase.target
    axes, points = kinematics.joint_axes(robot, f)
    out = screw_columns(axes, points, target)
    slide = robot.prismatic
    if slide.any():  # a prismatic joint moves the target along its axis, mm per mm
        out[:, :, slide] = np.moveaxis(axes[:, slide], 2, 1)
    return out


def parallel_links(robot: Robot) -> tuple[int, ...]:
    """0-based links i (i < J - 1) whose axes i and i+1 are nominally parallel (1-based: joints i+1, i+2)."""
    alpha = robot.dh[:, 1]
    return tuple(int(i) for i in range(robot.n_joints - 1) if abs(np.sin(alpha[i])) < PARALLEL_TOL)


def _ry(beta: np.ndarray) -> np.ndarray:
    """(..., 4, 4) homogeneous rotations about y."""
    c, s = np.cos(beta), np.sin(beta)
    out = np.zeros(np.shape(beta) + (4, 4))
    out[..., 0, 0], out[..., 0, 2], out[..., 1, 1], out[..., 2, 0], out[..., 2, 2], out[..., 3, 3] = c, s, 1.0, -s, c, 1.0
    return out


@dataclass(frozen=True, eq=False)
class HayatiModel(ModelBase):
    """DH with Hayati's beta_i in place of d_i on each nominally parallel link (module docstring)."""

    robot: Robot
    links: tuple[int, ...] = field(default=())  # 0-based links that carry beta; set by ``hayati_model``
    name: str = "dh-hayati"
    summary: str = "DH errors with Hayati's beta (rotation about y_i) in place of dd on nominally parallel consecutive axes"

    @property
    def names(self) -> tuple[str, ...]:
        names = param_names(self.robot.n_joints)
        for i in self.links:
            names[4 * i + 3] = f"dbeta{i + 1}"
        return tuple(names)

    @property
    def _beta_columns(self) -> np.ndarray:
        return np.array([4 * i + 3 for i in self.links], dtype=int)

    @property
    def length_mask(self) -> np.ndarray:
        mask = dh_length_mask(self.robot.n_joints)
        mask[self._beta_columns] = False
        return mask

    @property
    def units(self) -> tuple[str, ...]:
        return tuple("mm" if m else "rad" for m in self.length_mask)

    def default_bounds(self, length_mm=None, angle_rad=None):
        """As ``dh``: +-0.25 mm, +-0.05 rad, beta counted as an angle."""
        return symmetric_bounds(self.length_mask, SEED_LENGTH_MM if length_mm is None else length_mm, SEED_ANGLE_RAD if angle_rad is None else angle_rad)

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, 4J) -> DH errors with dd = 0 on the Hayati links (K, 4J), beta (K, J)."""
        dh = x.copy()
        beta = np.zeros((x.shape[0], self.robot.n_joints))
        cols = self._beta_columns
        beta[:, list(self.links)] = x[:, cols]
        dh[:, cols] = 0.0
        return dh, beta

    def positions(self, x, q, tool=None):
        x, one = batch(x)
        dh, beta = self._split(x)
        return single(kinematics.walk_positions(self.robot, dh, joint_angles(q), tool, beta=beta), one)

    def frames(self, x, q):
        dh, beta = self._split(np.atleast_2d(np.asarray(x, dtype=float)))
        links = kinematics.dh_transforms(self.robot, dh[0], np.atleast_2d(joint_angles(q))) @ _ry(beta[0])
        out = np.empty((links.shape[0], self.robot.n_joints + 1, 4, 4))
        out[:, 0] = self.robot.base  # DH frame 0 in the robot base frame
        for i in range(self.robot.n_joints):
            out[:, i + 1] = out[:, i] @ links[:, i]
        return out

    def joint_axes(self, x, q):
        return kinematics.joint_axes(self.robot, self.frames(x, q))

    def jacobian(self, x, q, tool=None):
        """Standard DH columns, with the a / alpha axis x taken before Ry(beta) and dbeta about y_i at o_i."""
        return self.jacobians(x, q, tool)[0]

    def jacobians(self, x, q, tool=None) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3, P) parameter Jacobian and (N, 3, J) joint Jacobian (``joint_jacobian``) from one pass over the frames.

        The same arithmetic as ``jacobian`` and ``joint_jacobian`` called apart (the +compliance
        models ask both at every LM iteration), without computing the frames three times."""
        x = np.asarray(x, dtype=float).reshape(-1)
        f = self.frames(x, q)
        tool = self.robot.tool if tool is None else np.asarray(tool, dtype=float)
        target = f[:, -1, :3, :3] @ tool + f[:, -1, :3, 3]
        return self._parameter_columns(x, f, target), joint_columns(self.robot, f, tool)

    def _parameter_columns(self, x, f, target):
        _, beta = self._split(x[None])
        before_ry = f[:, 1:] @ _ry(-beta[0])  # frame i without its final Ry(beta_i)
        x_axis, y_axis = before_ry[:, :, :3, 0], f[:, 1:, :3, 1]
        z_prev, o_prev, o_cur = f[:, :-1, :3, 2], f[:, :-1, :3, 3], f[:, 1:, :3, 3]
        n, j = f.shape[0], self.robot.n_joints
        jac = np.empty((n, 3, j, 4))
        jac[:, :, :, 0] = np.moveaxis(x_axis, 2, 1)
        jac[:, :, :, 1] = screw_columns(x_axis, o_cur, target)
        jac[:, :, :, 2] = screw_columns(z_prev, o_prev, target)
        jac[:, :, :, 3] = np.moveaxis(z_prev, 2, 1)
        for i in self.links:
            jac[:, :, i, 3] = screw_columns(y_axis[:, i : i + 1], o_cur[:, i : i + 1], target)[:, :, 0]
        return jac.reshape(n, 3, 4 * j)

    def world_terms(self, x) -> dict:
        """Ry(beta_i) ends link i: the placement E(0, 0, 0, 0, beta_i, 0) of frame i, exactly."""
        dh, beta = self._split(np.atleast_2d(np.asarray(x, dtype=float)))
        placements = np.zeros((self.robot.n_joints, 6))
        placements[:, 4] = beta[0]
        return {"dh_errors": dh[0].reshape(-1, 4), "base": np.zeros(6), "placements": placements}

    def describe(self) -> dict:
        out = super().describe()
        out["hayati_links"] = [i + 1 for i in self.links]
        out["form"] = "T_i = Rz(theta_i) Tz(d_i, nominal) Tx(a_i) Rx(alpha_i) Ry(beta_i) on the listed links"
        return out


def hayati_model(robot: Robot) -> HayatiModel:
    if robot.modified:
        raise InputError(f"model dh-hayati needs a standard-DH robot file; {robot.name} is written in modified DH")
    links = parallel_links(robot)
    if not links:
        raise InputError(
            f"model dh-hayati: robot {robot.name} has no nominally parallel consecutive joint axes "
            "(no link with alpha = 0 or 180 deg); use dh or joint-frames"
        )
    return HayatiModel(robot, links)
