"""``+compliance``: joint compliance driven by gravity, on top of any geometric model.

Physics (sim/compliance.py): each joint is a torsion spring of stiffness k_i between the motor
side, at the recorded angle q, and the link side q_link; at rest k (q_link - q) + g(q_link) = 0,
g the torque that holds the arm against gravity (models/masses.py). With c_i = 1 / k_i and to
first order in the sag (the sag is ~1e-3 rad, so g(q_link) - g(q) is ~1e-3 of g),

    q_link = q - c ⊙ g(q),    predicted = FK_geometric(x_geo; q_link)

The joint sags where gravity pulls: g is the torque the joint must supply, the spring supplies
it by winding up against the load. g is computed once per pose from the *nominal* geometry and
the *assumed* mass model (robot file masses, times ``--mass-scale``, plus the payload), which
may differ from the world's. The model is linear in c.

Parameters: the geometric model's, then c_i for the chosen joints (default all), in
micro-radians per newton metre, ``c<i>_urad_per_nm`` (1 urad/(N m) = 1e-6 rad/(N m); a joint of
k = 1e6 N m/rad has c = 1). This unit keeps the Jacobian columns near 1 mm per unit, like the
length parameters, so an unscaled least-squares solver sees a well-scaled problem. In the
identifiability analysis the c columns are grouped with the angles (length_mask False). A
joint whose axis is vertical (A1) never carries gravity torque: its c is reported unobservable.

Bounds: [0, C_BOUND] urad/(N m): a compliance is >= 0, and 200 covers joints down to
k = 5e3 N m/rad, softer than any industrial wrist.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.masses import MassModel, gravity_torque, mass_model
from calsim.models.robot import Robot

from .base import IdentificationModel, LinkSideModel, batch, joint_angles, per_pose_set, single

C_UNIT = 1e-6  # rad / (N m) per parameter unit (urad per N m)
C_BOUND = 200.0  # upper search bound, urad / (N m)


def assumed_masses(
    robot: Robot, meta: dict | None = None, *, payload_kg: float | None = None, payload_com_mm=None, mass_scale: float = 1.0
) -> MassModel:
    """The mass model the identifier assumes: the robot file's masses times ``mass_scale``, and the
    payload given here, else the dataset sidecar's ``joint_effects.compliance`` payload, else none."""
    effects = ((meta or {}).get("joint_effects") or {}).get("compliance") or {}
    if payload_kg is None and "payload_kg" in effects:
        payload_kg = effects["payload_kg"]
        if payload_com_mm is None:
            payload_com_mm = effects.get("payload_com_mm")
    masses = mass_model(robot)
    com = masses.payload_com_mm if payload_com_mm is None else payload_com_mm
    try:
        return masses.scaled(float(mass_scale)).with_payload(float(payload_kg or 0.0), com)
    except (TypeError, ValueError) as exc:
        raise InputError(f"payload / mass scale: {exc}") from None


@dataclass(frozen=True, eq=False)
class CompliantModel(LinkSideModel):
    geometric: IdentificationModel  # the geometric model it extends
    masses: MassModel  # what the identifier assumes
    joints: tuple[int, ...]  # 0-based joints with a compliance parameter
    _torque_cache: dict = field(default_factory=dict, repr=False)  # g of the last pose sets (base.per_pose_set): swarms and LM re-ask them each call

    @property
    def name(self) -> str:
        return f"{self.geometric.name}+compliance"

    @property
    def summary(self) -> str:
        return f"{self.geometric.summary}; plus gravity-driven joint compliance (urad per N m) on joints {', '.join(str(j + 1) for j in self.joints)}"

    @property
    def names(self) -> tuple[str, ...]:
        return self.geometric.names + tuple(f"c{j + 1}_urad_per_nm" for j in self.joints)

    @property
    def length_mask(self) -> np.ndarray:
        return np.concatenate([self.geometric.length_mask, np.zeros(len(self.joints), bool)])

    @property
    def units(self) -> tuple[str, ...]:
        return self.geometric.units + ("urad/(N m)",) * len(self.joints)

    def default_bounds(self, length_mm=None, angle_rad=None):
        lower, upper = self.geometric.default_bounds(length_mm, angle_rad)
        return np.concatenate([lower, np.zeros(len(self.joints))]), np.concatenate([upper, np.full(len(self.joints), C_BOUND)])

    def torque(self, q) -> np.ndarray:
        """(N, J) holding torques g(q), N m, nominal geometry, assumed masses."""
        return per_pose_set(self._torque_cache, joint_angles(q), lambda q_rad: gravity_torque(self.robot, self.masses, q_rad))

    def link_angles(self, x, q) -> np.ndarray:
        """(K, N, J) link-side angles q - c ⊙ g(q), rad, for x (K, P); (N, J) for x (P,)."""
        x, one = batch(x)
        q_rad = joint_angles(q)
        c = np.zeros((x.shape[0], self.robot.n_joints))
        c[:, list(self.joints)] = x[:, self.n_geometric :] * C_UNIT
        return single(q_rad[None] - c[:, None, :] * self.torque(q_rad)[None], one)

    def jacobian(self, x, q, tool=None):
        """Geometric columns at the link-side angles, then d/dc_i = -C_UNIT g_i(q) d target / d q_i."""
        x = np.asarray(x, dtype=float).reshape(-1)
        q_rad = joint_angles(q)
        q_link = self.link_angles(x, q_rad)
        geo, dq = self.geometric_jacobians(x, q_link, tool)  # dq: (N, 3, J)
        torque = self.torque(q_rad)  # (N, J)
        cols = -C_UNIT * dq[:, :, list(self.joints)] * torque[:, None, list(self.joints)]
        return np.concatenate([geo, cols], axis=2)

    def compliance(self, x) -> np.ndarray:
        """(J,) c_i, urad per N m, 0 on the joints without a compliance parameter."""
        c = np.zeros(self.robot.n_joints)
        c[list(self.joints)] = np.asarray(x, dtype=float).reshape(-1)[self.n_geometric :]
        return c

    def describe(self) -> dict:
        out = super().describe()
        out["geometric"] = self.geometric.describe()
        out["compliance"] = {
            "joints": [j + 1 for j in self.joints],
            "unit": "urad per N m (1e-6 rad / (N m)); stiffness k = 1e6 / c N m / rad",
            "assumed_masses": self.masses.describe(),
            "linearisation": "q_link = q - c * g(q), g from the nominal geometry",
        }
        return out


def compliant_model(geometric: IdentificationModel, masses: MassModel, joints=None) -> CompliantModel:
    """Compliance on ``joints`` (1-based; default every revolute joint). A prismatic joint is rigid
    in this model (its c would be a length per force, another unit and another physics); naming one
    is an InputError."""
    robot = geometric.robot
    n = robot.n_joints
    revolute = tuple(i for i in range(n) if not robot.prismatic[i])
    chosen = revolute if joints is None else tuple(sorted({int(j) - 1 for j in joints}))
    if not chosen or any(j < 0 or j >= n for j in chosen):
        raise InputError(f"compliance joints must be among 1..{n}, got {joints}")
    sliding = [j + 1 for j in chosen if robot.prismatic[j]]
    if sliding:
        raise InputError(f"compliance joints {sliding} are prismatic; the compliance model covers revolute joints (a prismatic joint stays rigid)")
    if len(masses.link_mass_kg) != n:
        raise InputError(f"mass model has {len(masses.link_mass_kg)} links, robot {geometric.robot.name} has {n} joints")
    return CompliantModel(geometric, masses, chosen)
