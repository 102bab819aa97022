"""``joint-frames``: a 6-D placement error per joint frame, a complete model in FIGAROH's sense.

The shared convention of the simulated world (models/world.py) and this model:

    target(q) = B · E(b) · prod_{i=1..J} [ DH_i(nominal_i, q_i) · E(p_i) ] · [tool; 1]

B: the robot's base (DH frame 0 in the robot base frame; the identity for DH files without
[base]); a prismatic joint's DH_i slides d instead of turning theta (models/kinematics.py).
DH_i: the robot file's nominal link transform (models/kinematics.dh_transforms, standard or
modified DH, joint sign included); E(p) = models.transforms.placement(p) = Trans(p[0:3] mm) ·
Rz(p[5]) Ry(p[4]) Rx(p[3]); b (6,): base placement error; p_i (6,): placement error of DH frame
i (p_J: of the flange, carrying the target). x = (b, p_1, ..., p_J), 6 (J + 1) parameters, named
``f0_x_mm, f0_y_mm, f0_z_mm, f0_rx_rad, f0_ry_rad, f0_rz_rad, f1_x_mm, ..., fJ_rz_rad`` (f0, not
"base", so the names never collide with the ``--estimate base`` frame block's).

The model is redundant by design: a joint's rotation about its own axis duplicates the joint
offset, a translation along it the next frame's, and so on. It is reduced to its identifiable
base by the identifiability QR (optim/identifiability.py), on which LM solves; the swarms
search the whole box.

Jacobian (analytic): for a placement E(p) = Trans(t) · Rz Ry Rx sitting after the chain L, a
translation t_k moves the target along L_R e_k; the rotations act about the point L · t (the
frame's origin) about the axes L_R e_z, L_R Rz e_y, L_R Rz Ry e_x (rz, ry, rx respectively).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calsim.models import kinematics
from calsim.models.robot import Robot
from calsim.models.transforms import placement, rotation

from .base import ModelBase, batch, joint_angles, per_pose_set, screw_columns, single, symmetric_bounds
from .kernels import frames_walk

BOUND_MM, BOUND_RAD = 1.0, 0.01  # default search box: +-1 mm, +-10 mrad per placement entry
_FIELDS = (("x", "mm"), ("y", "mm"), ("z", "mm"), ("rx", "rad"), ("ry", "rad"), ("rz", "rad"))


@dataclass(frozen=True, eq=False)
class JointFramesModel(ModelBase):
    robot: Robot
    name: str = "joint-frames"
    summary: str = "6-D placement error (x, y, z, rx, ry, rz) of the base and of every DH frame: complete, reduced by QR"
    _links_cache: dict = field(default_factory=dict, repr=False)  # nominal links of the last pose sets (base.per_pose_set): LM asks at the same poses each iteration
    _chain_cache: dict = field(default_factory=dict, repr=False)  # the last chain (``_chain``)

    @property
    def n_params(self) -> int:
        return 6 * (self.robot.n_joints + 1)  # len(names), without building them (asked on every call)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"f{i}_{c}_{u}" for i in range(self.robot.n_joints + 1) for c, u in _FIELDS)

    @property
    def length_mask(self) -> np.ndarray:
        return np.tile([True, True, True, False, False, False], self.robot.n_joints + 1)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(u for _ in range(self.robot.n_joints + 1) for _, u in _FIELDS)

    def default_bounds(self, length_mm=None, angle_rad=None):
        """+-1 mm, +-0.01 rad: assembly tolerances (docs/models.md), not the seed's DH box."""
        return symmetric_bounds(self.length_mask, BOUND_MM if length_mm is None else length_mm, BOUND_RAD if angle_rad is None else angle_rad)

    def _nominal(self, q: np.ndarray) -> np.ndarray:
        """(N, J, 4, 4) nominal link transforms at q (N, J); those of the last pose sets are kept (read-only)."""
        return per_pose_set(self._links_cache, q, self._nominal_links)

    def _nominal_links(self, q: np.ndarray) -> np.ndarray:
        links = kinematics.dh_transforms(self.robot, np.zeros(self.robot.n_params), q)
        links.flags.writeable = False
        return links

    def _split_links(self) -> tuple[np.ndarray, np.ndarray]:
        """Constant parts of the nominal links, DH_i = pre_i Rz(theta_i) post_i: (J, 4, 4) each."""
        dh = self.robot.dh
        j = self.robot.n_joints
        zero = np.zeros((1, j))
        if self.robot.modified:  # Rx(alpha) Tx(a) | Rz | Tz(d)
            pre = kinematics.link_matrices(self.robot, dh * [1, 1, 0, 0], zero)[0]
            post = kinematics.link_matrices(self.robot, dh * [0, 0, 0, 1], zero)[0]
        else:  # Rz | Tz(d) Tx(a) Rx(alpha)
            pre = np.broadcast_to(np.eye(4), (j, 4, 4))
            post = kinematics.link_matrices(self.robot, dh, zero)[0]
        return np.ascontiguousarray(pre), np.ascontiguousarray(post)

    def positions(self, x, q, tool=None):
        x, one = batch(x)
        k, j = x.shape[0], self.robot.n_joints
        places = placement(x.reshape(k, j + 1, 6))  # (K, J+1, 4, 4)
        q = joint_angles(q)
        q3 = np.ascontiguousarray(q if q.ndim == 3 else q[None])
        tool = self.robot.tool if tool is None else np.asarray(tool, dtype=float)
        tool = np.ascontiguousarray(np.broadcast_to(tool, (k, 3)))
        if self.robot.has_prismatic:
            return single(kinematics.to_base(self.robot, self._sliding_positions(places, q3, tool)), one)
        pre, post = self._split_links()
        out = np.empty((k, q3.shape[1], 3))
        frames_walk(places, pre, post, self.robot.dh[:, 2].copy(), self.robot.signs, q3, tool, out)
        return single(kinematics.to_base(self.robot, out), one)

    def _sliding_positions(self, places: np.ndarray, q3: np.ndarray, tool: np.ndarray) -> np.ndarray:
        """(K, N, 3) targets in DH frame 0 with 4x4 links (numpy): the path of robots with prismatic joints.

        places (K, J+1, 4, 4); q3 (K or 1, N, J), rad / mm; tool (K, 3) mm.
        """
        links = np.stack([self._nominal(qk) for qk in q3])  # (Kq, N, J, 4, 4)
        v = np.broadcast_to(tool[:, None, :, None], (places.shape[0], q3.shape[1], 3, 1))
        for i in range(self.robot.n_joints, 0, -1):
            v = places[:, None, i, :3, :3] @ v + places[:, None, i, :3, 3:]
            v = links[:, :, i - 1, :3, :3] @ v + links[:, :, i - 1, :3, 3:]
        return (places[:, None, 0, :3, :3] @ v + places[:, None, 0, :3, 3:])[..., 0]

    def _chain(self, x, q):
        """Frames before each DH_i (N, J, 4, 4), after each DH_i (N, J, 4, 4), and F_0..F_J (N, J+1, 4, 4), read-only.

        The last chain is kept: a frame-block Jacobian asks the flange frames (``frames``) right
        after ``jacobian`` at the same x and poses (optim/frames.py), and gets the same arrays.
        """
        x = np.asarray(x, dtype=float).reshape(self.robot.n_joints + 1, 6)
        angles = np.ascontiguousarray(np.atleast_2d(joint_angles(q)), dtype=float)
        key = (x.tobytes(), angles.shape, angles.tobytes())
        if self._chain_cache.get("key") != key:
            chain = self._walk(x, angles)
            for part in chain:
                part.flags.writeable = False
            self._chain_cache.update(key=key, value=chain)
        return self._chain_cache["value"]

    def _walk(self, x: np.ndarray, angles: np.ndarray):
        places = placement(x)  # (J+1, 4, 4)
        links = self._nominal(angles)  # (N, J, 4, 4)
        n, j = links.shape[0], self.robot.n_joints
        out = np.empty((n, j + 1, 4, 4))
        after = np.empty((n, j, 4, 4))
        out[:, 0] = self.robot.base @ places[0] if self.robot.has_base else places[0]  # E(b) acts in DH frame 0, placed at the robot's base
        for i in range(j):
            after[:, i] = out[:, i] @ links[:, i]
            out[:, i + 1] = after[:, i] @ places[i + 1]
        return out[:, :-1], after, out

    def frames(self, x, q):
        return self._chain(x, q)[2]

    def joint_axes(self, x, q):
        before, after, _ = self._chain(x, q)
        frame = after if self.robot.modified else before  # the frame whose z is joint i's axis
        return frame[:, :, :3, 2] * self.robot.signs[:, None], frame[:, :, :3, 3]

    def jacobian(self, x, q, tool=None):
        return self._parameter_jacobian(x, q, tool)[0]

    def jacobians(self, x, q, tool=None) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3, P) parameter Jacobian and (N, 3, J) joint Jacobian (``joint_jacobian``) from one chain."""
        jac, before, after, target = self._parameter_jacobian(x, q, tool)
        frame = after if self.robot.modified else before  # joint_axes' frames, the same chain
        joint = screw_columns(frame[:, :, :3, 2] * self.robot.signs[:, None], frame[:, :, :3, 3], target)
        return jac, joint

    def _parameter_jacobian(self, x, q, tool):
        """(N, 3, P) parameter Jacobian, with the chain's frames before / after each DH_i and the target (N, 3)."""
        x = np.asarray(x, dtype=float).reshape(self.robot.n_joints + 1, 6)
        before, after, f = self._chain(x, q)
        n, j = f.shape[0], self.robot.n_joints
        tool = self.robot.tool if tool is None else np.asarray(tool, dtype=float)
        target = f[:, -1, :3, :3] @ tool + f[:, -1, :3, 3]
        left = np.concatenate([np.broadcast_to(self.robot.base, (n, 1, 4, 4)), after], axis=1)[:, :, :3, :3]  # L_R per block
        rz = rotation(x[:, 3:] * np.array([0.0, 0.0, 1.0]))  # (J+1, 3, 3)
        rzy = rotation(x[:, 3:] * np.array([0.0, 1.0, 0.0]))
        rzy = rz @ rzy
        axes = np.stack(
            [
                left[..., :, 0],
                left[..., :, 1],
                left[..., :, 2],
                np.einsum("njab,jb->nja", left, rzy[:, :, 0]),
                np.einsum("njab,jb->nja", left, rz[:, :, 1]),
                left[..., :, 2],
            ],
            axis=2,
        )  # (N, J+1, 6, 3): translation directions, then rx, ry, rz rotation axes
        origin = f[:, :, :3, 3]  # L · t: the frame origin after each placement
        jac = np.empty((n, 3, j + 1, 6))
        jac[:, :, :, :3] = np.moveaxis(axes[:, :, :3], 3, 1)
        for r in range(3):
            jac[:, :, :, 3 + r] = screw_columns(axes[:, :, 3 + r], origin, target)
        return jac.reshape(n, 3, 6 * (j + 1)), before, after, target

    def world_terms(self, x) -> dict:
        """(b, p_1..p_J) are the world's base and placements (the shared convention, module docstring)."""
        places = np.asarray(x, dtype=float).reshape(self.robot.n_joints + 1, 6)
        return {"dh_errors": np.zeros((self.robot.n_joints, 4)), "base": places[0].copy(), "placements": places[1:].copy()}

