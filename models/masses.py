"""Mass model of an arm and the joint torques gravity asks of it.

A mass model is what an identifier assumes about the arm's masses (the compliance models in
optim/idmodels/compliance.py); it may differ from the simulated world's. Per link i (the body
joint i moves): a mass m_i (kg) and a centre of mass c_i (mm) in DH frame i; plus a payload
(kg) with its centre of mass in the flange frame (DH frame J).

Default centre of mass (a robot file's ``mass_kg`` without ``com_mm``): the middle of the link's
segment between the joint axes' frame origins, as sim/compliance.py places the simulated masses.
Standard DH: the middle of o_{i-1} -> o_i, seen from frame i, 0.5 (-a_i, -d_i sin alpha_i,
-d_i cos alpha_i). Modified DH (frame i sits on joint i's axis): the middle of o_i -> o_{i+1},
0.5 (a, -d sin alpha, d cos alpha) of row i+1, and the frame origin for the last link.

Gravity torque g(q) (N m), in the joint variables' directions: the torque joint i must supply
to hold the arm still, g_i = -u_i . sum_{bodies b moved by joint i} (r_b - o_i) x m_b g_vec, with
u_i the joint's positive axis (s_i z), o_i a point on it, g_vec = (0, 0, -GRAVITY) m/s^2 in the
base frame (z up, as in the MuJoCo world). It is the ``g`` of sim/compliance.py's equilibrium
k (q - q_cmd) + g(q) = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import kinematics
from calsim.files.exceptions import InputError
from .robot import Robot

GRAVITY = 9.81  # m/s^2, MuJoCo's default |gravity|
MM = 1e-3  # metres per millimetre
DEFAULT_PAYLOAD_COM_MM = (0.0, 0.0, 100.0)  # as sim/compliance.py's presets


@dataclass(frozen=True)
class MassModel:
    link_mass_kg: tuple[float, ...]  # (J,) m_i
    link_com_mm: tuple[tuple[float, float, float], ...]  # (J, 3) c_i in DH frame i
    payload_kg: float = 0.0  # mass on the flange
    payload_com_mm: tuple[float, float, float] = DEFAULT_PAYLOAD_COM_MM  # its centre of mass, flange frame

    def __post_init__(self):
        if len(self.link_com_mm) != len(self.link_mass_kg):
            raise InputError(f"mass model: {len(self.link_mass_kg)} masses but {len(self.link_com_mm)} centres of mass")
        if not all(math.isfinite(m) and m >= 0 for m in (*self.link_mass_kg, self.payload_kg)):
            raise InputError("mass model: masses must be finite and >= 0 kg")

    def scaled(self, factor: float) -> MassModel:
        """Link masses times ``factor`` (the payload unchanged): a user's rough knowledge of the arm."""
        if not (math.isfinite(factor) and factor >= 0):
            raise InputError(f"mass scale must be a finite number >= 0, got {factor}")
        return replace(self, link_mass_kg=tuple(m * factor for m in self.link_mass_kg))

    def with_payload(self, payload_kg: float, com_mm=None) -> MassModel:
        com = self.payload_com_mm if com_mm is None else tuple(float(v) for v in com_mm)
        if not (math.isfinite(payload_kg) and payload_kg >= 0) or len(com) != 3 or not all(map(math.isfinite, com)):
            raise InputError(f"payload must be a finite mass >= 0 kg with a centre of mass (3 numbers, mm), got {payload_kg}, {com}")
        return replace(self, payload_kg=float(payload_kg), payload_com_mm=com)

    def describe(self) -> dict:
        return {
            "link_mass_kg": list(self.link_mass_kg),
            "link_com_mm": [list(c) for c in self.link_com_mm],
            "payload_kg": self.payload_kg,
            "payload_com_mm": list(self.payload_com_mm),
        }


def default_com_mm(robot: Robot) -> np.ndarray:
    """(J, 3) the middle of each link's segment, mm, in its DH frame (module docstring)."""
    dh = robot.dh
    a, alpha, d = dh[:, 0], dh[:, 1], dh[:, 3]
    if not robot.modified:
        return 0.5 * np.stack([-a, -d * np.sin(alpha), -d * np.cos(alpha)], axis=1)
    nxt = np.stack([a, -d * np.sin(alpha), d * np.cos(alpha)], axis=1)[1:]  # o_{i+1} in frame i
    return 0.5 * np.vstack([nxt, np.zeros((1, 3))])


def mass_model(robot: Robot, *, payload_kg: float = 0.0, payload_com_mm=DEFAULT_PAYLOAD_COM_MM) -> MassModel:
    """The mass model a robot file describes (``mass_kg``, ``com_mm`` per joint) with a payload."""
    if not robot.has_masses:
        raise InputError(
            f"robot {robot.name} has no masses; a compliance model needs mass_kg (and optionally com_mm) "
            "for every [[joint]] of the robot file"
        )
    default = default_com_mm(robot)
    com = tuple(tuple(float(v) for v in (j.com_mm if j.com_mm is not None else default[i])) for i, j in enumerate(robot.joints))
    return MassModel(tuple(float(j.mass_kg) for j in robot.joints), com).with_payload(payload_kg, payload_com_mm)


def gravity_torque(robot: Robot, masses: MassModel, q: np.ndarray, errors=None) -> np.ndarray:
    """(N, J) holding torques g(q), N m (a prismatic joint: the force along its axis, N), at joint variables q (N, J) rad / mm, of the arm nominal + errors (4J,)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    errors = np.zeros(robot.n_params) if errors is None else np.asarray(errors, dtype=float)
    f = kinematics.frames(robot, errors, q)  # (N, J+1, 4, 4)
    rot, org = f[:, 1:, :3, :3], f[:, 1:, :3, 3]  # frames 1..J
    points = org + np.einsum("njab,jb->nja", rot, np.asarray(masses.link_com_mm, float))  # (N, J, 3) mm
    weights = np.asarray(masses.link_mass_kg, float)
    payload = f[:, -1, :3, :3] @ np.asarray(masses.payload_com_mm, float) + f[:, -1, :3, 3]
    points = np.concatenate([points, payload[:, None, :]], axis=1)  # (N, J+1, 3)
    weights = np.append(weights, masses.payload_kg)
    axis, origin = kinematics.joint_axes(robot, f)  # (N, J, 3)
    force = np.array([0.0, 0.0, -GRAVITY])
    out = np.empty(q.shape)
    for i in range(robot.n_joints):
        moved = slice(i, None)  # link i onwards, and the payload, turn with joint i
        if robot.prismatic[i]:  # a slide holds the weight it carries along its axis: a force, N
            out[:, i] = -np.einsum("nk,k->n", axis[:, i], weights[moved].sum() * force)
            continue
        lever = (points[:, moved] - origin[:, i, None, :]) * MM  # (N, B, 3) m
        moment = np.cross(lever, weights[moved, None] * force).sum(axis=1)  # (N, 3) N m
        out[:, i] = -np.einsum("nk,nk->n", axis[:, i], moment)
    return out
