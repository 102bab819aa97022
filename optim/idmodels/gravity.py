"""``+gravity``: lumped gravity compliance, on top of any geometric model, with no mass model.

``+compliance`` (compliance.py) sags joint i by c_i g_i(q), g from an assumed mass model; a wrong
mass model leaves a wrong sag shape. The holding torque is linear in the links' mass moments
(as in dynamic identification's base inertial parameters): with link j's mass m_j and centre of
mass c_j (DH frame j, the payload merged into link J, on which it rides),

    g_i(q) = sum_{j >= i} [ m_j g phi_ij0(q) + sum_k m_j g c_jk phi_ijk(q) ]
    phi_ij0 = -u_i . ((o_j - o_ai) x g_hat)  (m),   phi_ijk = -u_i . ((R_j e_k) x g_hat)  (1)

u_i, o_ai joint i's axis and a point on it, o_j, R_j link frame j, g_hat = (0, 0, -1) (z up), all
at the nominal geometry. So the sag q_link = q - c ⊙ g(q) is linear in the products

    theta_ij0 = c_i m_j g   (urad per m of lever),   theta_ijk = c_i m_j g c_jk   (urad),

for every joint i and link j >= i: 4 J (J + 1) / 2 parameters (84 for six joints), named
``g<i>_<j>_m`` / ``g<i>_<j>_mx`` / ``_my`` / ``_mz``. They are free parameters, no longer tied to
one compliance and one mass per link (that relaxation is what makes them identifiable without
masses); many are not identifiable from positions (joint 1 vertical: no torque; products that
only shift a joint zero, which dtheta holds; combinations of links the regressor cannot tell
apart): the identifiability analysis (QR with column scaling, optim/identifiability.py) picks a
basis and reports the identifiable count, and LM estimates that basis only. A payload change
changes the lumped parameters: identify with the payload the arm will carry.

    predicted = FK_geometric(x_geo; q - 1e-6 Phi(q) theta),   Phi (N, J, M) from the nominal geometry

Bounds for the swarms: +-G_BOUND in these units (c = 12 urad/(N m) on a 40 kg link at 1 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calsim.models.lumped_gravity import G_UNIT, TERMS, gravity_regressor, parameter_layout  # noqa: F401  (models/: the exported arm uses it too)

from .base import IdentificationModel, LinkSideModel, batch, joint_angles, per_pose_set, single

G_BOUND = 5000.0  # swarm search bound, urad (per m for the mass terms)


@dataclass(frozen=True, eq=False)
class GravityModel(LinkSideModel):
    geometric: IdentificationModel  # the geometric model it extends
    _cache: dict = field(default_factory=dict, repr=False)  # Phi of the last pose sets (base.per_pose_set)

    @property
    def name(self) -> str:
        return f"{self.geometric.name}+gravity"

    @property
    def summary(self) -> str:
        return f"{self.geometric.summary}; plus lumped gravity compliance (compliance x mass moment products, no mass model)"

    @property
    def layout(self) -> tuple[tuple[int, int, int], ...]:
        return parameter_layout(self.robot.n_joints)

    @property
    def names(self) -> tuple[str, ...]:
        return self.geometric.names + tuple(f"g{i + 1}_{j + 1}_{TERMS[k]}" for i, j, k in self.layout)

    @property
    def length_mask(self) -> np.ndarray:
        return np.concatenate([self.geometric.length_mask, np.zeros(len(self.layout), bool)])

    @property
    def units(self) -> tuple[str, ...]:
        return self.geometric.units + tuple("urad/m" if k == 0 else "urad" for _, _, k in self.layout)

    def default_bounds(self, length_mm=None, angle_rad=None):
        lower, upper = self.geometric.default_bounds(length_mm, angle_rad)
        n = len(self.layout)
        return np.concatenate([lower, np.full(n, -G_BOUND)]), np.concatenate([upper, np.full(n, G_BOUND)])

    def regressor(self, q) -> np.ndarray:
        return per_pose_set(self._cache, joint_angles(q), lambda q_rad: gravity_regressor(self.robot, q_rad))

    def link_angles(self, x, q) -> np.ndarray:
        """(K, N, J) q - 1e-6 Phi(q) theta, rad, for x (K, P); (N, J) for x (P,)."""
        x, one = batch(x)
        q_rad = joint_angles(q)
        sag = G_UNIT * np.einsum("njm,km->knj", self.regressor(q_rad), x[:, self.n_geometric :])
        return single(q_rad[None] - sag, one)

    def jacobian(self, x, q, tool=None):
        """Geometric columns at the link-side angles, then d/dtheta_m = -G_UNIT Phi_im(q) d target / d q_i."""
        x = np.asarray(x, dtype=float).reshape(-1)
        q_rad = joint_angles(q)
        q_link = self.link_angles(x, q_rad)
        geo, dq = self.geometric_jacobians(x, q_link, tool)  # dq: (N, 3, J)
        cols = -G_UNIT * np.einsum("naj,njm->nam", dq, self.regressor(q_rad))
        return np.concatenate([geo, cols], axis=2)

    def describe(self) -> dict:
        out = super().describe()
        out["geometric"] = self.geometric.describe()
        out["gravity"] = {
            "parameters": "theta_ij0 = c_i m_j g (urad per m), theta_ijk = c_i m_j g c_jk (urad), joint i, link j >= i (payload in link J)",
            "linearisation": "q_link = q - 1e-6 Phi(q) theta, Phi from the nominal geometry (optim/idmodels/gravity.py)",
        }
        return out


def gravity_model(geometric: IdentificationModel) -> GravityModel:
    return GravityModel(geometric)
