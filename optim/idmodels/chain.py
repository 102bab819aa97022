"""Modifiers that compose: a geometric model followed by joint-angle terms, in the manner of
optax's ``chain`` (docs/models.md, "Composing modifiers").

A *joint term* changes the angle the geometry sees, linearly in its own parameters x_t:

    q_link = q + sum_t B_t(q) x_t,     B_t (N, J, M_t) = d q_link / d x_t at the recorded q

``+compliance`` (B = -1e-6 g_i(q) on joint i), ``+gravity`` (B = -1e-6 Phi(q)) and ``+harmonics``
(B = the sin / cos of q and 2q) are such terms; every term is evaluated at the recorded angles,
to first order, exactly as each modifier alone does. ``ChainModel`` is the geometric model at
q_link; its parameters are the geometric model's, then each term's in chain order, and its
Jacobian columns are the geometric ones at q_link, then dq . B_t per term. A term says which
exporters can write it (``exports``, a set of "toml" / "urdf" / "mjcf") and the refusal line
for the others; nothing downstream asks which term it is.

Each term offers: ``key``, ``names``, ``units``, ``bounds(angle_rad)``, ``basis(q)``,
``describe()``, ``arm_fields(x_t)`` (its CalibratedArm fields), ``exports``, ``refusal``. ``CompliantTerm`` and ``GravityTerm`` read the single
modifiers' models (compliance.py, gravity.py), so their physics lives in one place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import IdentificationModel, LinkSideModel, batch, joint_angles, single
from .compliance import C_BOUND, C_UNIT, CompliantModel
from .gravity import G_BOUND, G_UNIT, GravityModel


class _SingleModifierTerm:
    """A joint term read off a single modifier's model (its parameters after the geometric ones)."""

    @property
    def names(self):
        return self.model.names[self.model.n_geometric :]

    @property
    def units(self):
        return self.model.units[self.model.n_geometric :]

    def describe(self) -> dict:
        return self.model.describe()[self.key]


@dataclass(frozen=True, eq=False)
class CompliantTerm(_SingleModifierTerm):
    """``+compliance`` as a joint term (assumed masses, one c per chosen joint, urad per N m)."""

    model: CompliantModel  # the single modifier's model: torques, joints, masses
    key = "compliance"
    exports = frozenset({"toml", "mjcf"})  # MJCF: joint stiffness
    refusal = "URDF cannot express the joint compliance of model {model!r}; use --export-mjcf (joint stiffness) or the calibrated.toml"

    def bounds(self, angle_rad=None):
        m = len(self.model.joints)
        return np.zeros(m), np.full(m, C_BOUND)

    def basis(self, q) -> np.ndarray:
        torque = self.model.torque(joint_angles(q))  # (N, J)
        out = np.zeros(torque.shape + (len(self.model.joints),))
        for k, j in enumerate(self.model.joints):
            out[:, j, k] = -C_UNIT * torque[:, j]
        return out

    def arm_fields(self, x_term) -> dict:
        c = np.zeros(self.model.robot.n_joints)
        c[list(self.model.joints)] = x_term
        return {"compliance_urad_per_nm": c, "masses": self.model.masses}


@dataclass(frozen=True, eq=False)
class GravityTerm(_SingleModifierTerm):
    """``+gravity`` as a joint term (lumped compliance x mass-moment products)."""

    model: GravityModel  # the single modifier's model: layout, regressor cache
    key = "gravity"
    exports = frozenset({"toml"})
    refusal = "URDF and MJCF cannot express the lumped gravity sag of model {model!r} (no stiffness and masses behind it); it is in the calibrated.toml"

    def bounds(self, angle_rad=None):
        m = len(self.model.layout)
        return np.full(m, -G_BOUND), np.full(m, G_BOUND)

    def basis(self, q) -> np.ndarray:
        return -G_UNIT * self.model.regressor(joint_angles(q))

    def arm_fields(self, x_term) -> dict:
        return {"gravity_terms_urad": np.asarray(x_term, float)}


@dataclass(frozen=True, eq=False)
class ChainModel(LinkSideModel):
    """A geometric model at q_link = q + sum_t B_t(q) x_t (module docstring)."""

    geometric: IdentificationModel  # the geometric model; its parameters come first
    terms: tuple  # joint terms, in chain order

    @property
    def name(self) -> str:
        return self.geometric.name + "".join(f"+{t.key}" for t in self.terms)

    @property
    def summary(self) -> str:
        return f"{self.geometric.summary}; plus " + ", ".join(t.key for t in self.terms) + " (joint-angle terms, optim/idmodels/chain.py)"

    @property
    def spans(self) -> tuple[slice, ...]:
        """Each term's slice of x."""
        out, start = [], self.n_geometric
        for t in self.terms:
            out.append(slice(start, start + len(t.names)))
            start += len(t.names)
        return tuple(out)

    @property
    def names(self) -> tuple[str, ...]:
        return self.geometric.names + tuple(n for t in self.terms for n in t.names)

    @property
    def units(self) -> tuple[str, ...]:
        return self.geometric.units + tuple(u for t in self.terms for u in t.units)

    @property
    def length_mask(self) -> np.ndarray:
        return np.concatenate([self.geometric.length_mask, np.zeros(self.n_params - self.n_geometric, bool)])

    def default_bounds(self, length_mm=None, angle_rad=None):
        lower, upper = self.geometric.default_bounds(length_mm, angle_rad)
        parts = [t.bounds(angle_rad) for t in self.terms]
        return np.concatenate([lower, *(p[0] for p in parts)]), np.concatenate([upper, *(p[1] for p in parts)])

    def term(self, key: str):
        """The term of ``key`` and its slice of x, or (None, None)."""
        for t, span in zip(self.terms, self.spans):
            if t.key == key:
                return t, span
        return None, None

    def link_angles(self, x, q) -> np.ndarray:
        """(K, N, J) q + sum_t B_t(q) x_t, rad, for x (K, P); (N, J) for x (P,)."""
        x, one = batch(x)
        q_rad = joint_angles(q)
        out = np.repeat(q_rad[None], x.shape[0], axis=0)
        for t, span in zip(self.terms, self.spans):
            out = out + np.einsum("njm,km->knj", t.basis(q_rad), x[:, span])
        return single(out, one)

    def jacobian(self, x, q, tool=None):
        """Geometric columns at q_link, then dq . B_t for each term."""
        x = np.asarray(x, dtype=float).reshape(-1)
        q_rad = joint_angles(q)
        geo, dq = self.geometric_jacobians(x, self.link_angles(x, q_rad), tool)  # dq: (N, 3, J)
        cols = [np.einsum("naj,njm->nam", dq, t.basis(q_rad)) for t in self.terms]
        return np.concatenate([geo, *cols], axis=2)

    def arm_terms(self, x) -> dict:
        """CalibratedArm fields (models/calibrated.py) of every term at x (P,)."""
        x = np.asarray(x, float).reshape(-1)
        out = {}
        for t, span in zip(self.terms, self.spans):
            out.update(t.arm_fields(x[span]))
        return out

    def describe(self) -> dict:
        out = super().describe()
        out["geometric"] = self.geometric.describe()
        for t in self.terms:
            out[t.key] = t.describe()
        return out
