"""``+thermal``: every length of the arm scales with the room temperature of its measurement.

An arm's links, its tool and its mounting expand together; over a campaign whose room warms by a
few kelvin that is a uniform scale of the arm about its mounting point, the origin of the robot
base frame's nominal base B (``Robot.base``; the base frame's origin for the presets):

    p(T) = o + (1 + 1e-6 alpha (T - T0)) (p_model - o),     o = B's translation, mm

p_model the wrapped model's prediction (geometric model and joint terms), T the row's temperature
(deg C, ``Dataset.temperature_c``, ``--temperature-column``), T0 the identification campaign's
mean temperature (recorded in result.json: the geometry identified is the arm at T0), alpha one
parameter in ppm per kelvin (1e-6 / K; ``alpha_ppm_per_k``; steel about 12, aluminium 23). The
unit keeps alpha's Jacobian column (1e-6 dT |p - o|) of the order of the angles' columns. A
scale about a point commutes with rotations, so an estimated base / tool frame (optim/frames.py)
composes with it unchanged.

The model needs the temperature of every row it predicts: ``bind_rows(dataset)`` returns the
model holding that dataset's temperatures (the first binding fixes T0 to their mean; a held-out
set keeps it), ``select_rows(rows)`` a slice of them for the Jacobian's chunks. Unbound (no
temperatures), it predicts at T0. Its simulated counterpart is sim/thermal.py.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calsim.files.exceptions import InputError

from .base import IdentificationModel, ModelBase, batch, single

ALPHA_UNIT = 1e-6  # 1/K per parameter unit (ppm per kelvin)
ALPHA_BOUND = 100.0  # swarm search bound, ppm/K (ten times aluminium's expansion)
exports = frozenset({"toml"})  # URDF / MJCF have no temperature


@dataclass(frozen=True, eq=False)
class ThermalModel(ModelBase):
    inner: IdentificationModel  # the model it scales (geometric + joint terms); its parameters come first
    temperature_c: np.ndarray | None = None  # (N,) the bound rows' temperatures, deg C; None: at T0
    reference_c: float | None = None  # T0, deg C: the identification campaign's mean
    key = "thermal"
    exports = exports
    refusal = "URDF and MJCF cannot express the thermal expansion of model {model!r} (no temperature in them); it is in the calibrated.toml"

    @property
    def robot(self):
        return self.inner.robot

    @property
    def name(self) -> str:
        return f"{self.inner.name}+thermal"

    @property
    def summary(self) -> str:
        return f"{self.inner.summary}; plus thermal expansion of every length, 1 + alpha (T - T0), alpha ppm/K"

    @property
    def n_inner(self) -> int:
        return self.inner.n_params

    @property
    def names(self) -> tuple[str, ...]:
        return self.inner.names + ("alpha_ppm_per_k",)

    @property
    def units(self) -> tuple[str, ...]:
        return self.inner.units + ("ppm/K",)

    @property
    def length_mask(self) -> np.ndarray:
        return np.concatenate([self.inner.length_mask, [False]])

    @property
    def terms(self) -> tuple:
        return getattr(self.inner, "terms", ())

    def default_bounds(self, length_mm=None, angle_rad=None):
        lower, upper = self.inner.default_bounds(length_mm, angle_rad)
        return np.append(lower, -ALPHA_BOUND), np.append(upper, ALPHA_BOUND)

    # -- the rows' temperatures ------------------------------------------------------------
    def bind_rows(self, dataset) -> ThermalModel:
        """This model with ``dataset``'s temperatures; T0 their mean unless already fixed."""
        t = getattr(dataset, "temperature_c", None)
        if t is None:
            raise InputError(f"model {self.name!r} needs each row's temperature: name the data's column with --temperature-column "
                             "(calsim simulate --thermal-drift writes one)")
        t = np.asarray(t, float)
        t0 = float(np.mean(t)) if self.reference_c is None else self.reference_c
        return replace(self, temperature_c=t, reference_c=t0)

    def select_rows(self, rows) -> ThermalModel:
        """The rows ``rows`` (a slice or index array) of the bound temperatures; None: unbound (at T0)."""
        if rows is None or self.temperature_c is None:
            return replace(self, temperature_c=None)
        return replace(self, temperature_c=self.temperature_c[rows])

    def delta_t(self, n: int) -> np.ndarray:
        """(n,) T - T0, K, of the n rows asked for."""
        if self.temperature_c is None:
            return np.zeros(n)
        if len(self.temperature_c) != n:
            raise ValueError(f"thermal model bound to {len(self.temperature_c)} rows, asked for {n}")
        return self.temperature_c - self.reference_c

    @property
    def origin(self) -> np.ndarray:
        """(3,) the point the arm expands about: the nominal base's translation, mm."""
        return np.asarray(self.robot.base, float)[:3, 3]

    # -- kinematics ----------------------------------------------------------------------------
    def _scale(self, x, n) -> np.ndarray:
        """(K, n) 1 + 1e-6 alpha (T - T0) for x (K, P)."""
        return 1.0 + ALPHA_UNIT * x[:, -1:] * self.delta_t(n)[None]

    def positions(self, x, q, tool=None):
        x, one = batch(x)
        p = self.inner.positions(x[:, : self.n_inner], q, tool)
        p = p if p.ndim == 3 else p[None]
        o = self.origin
        return single(o + self._scale(x, p.shape[1])[..., None] * (p - o), one)

    def frames(self, x, q):
        x = np.asarray(x, float).reshape(-1)
        f = np.array(self.inner.frames(x[: self.n_inner], q))
        s = self._scale(x[None], f.shape[0])[0]
        o = self.origin
        f[..., :3, 3] = o + s[:, None, None] * (f[..., :3, 3] - o)
        return f

    def joint_axes(self, x, q):
        x = np.asarray(x, float).reshape(-1)
        axes, points = self.inner.joint_axes(x[: self.n_inner], q)
        s = self._scale(x[None], points.shape[0])[0]
        return axes, self.origin + s[:, None, None] * (points - self.origin)

    def jacobian(self, x, q, tool=None):
        """s * the inner columns, then d/d alpha = 1e-6 (T - T0) (p_model - o)."""
        x = np.asarray(x, float).reshape(-1)
        inner = self.inner.jacobian(x[: self.n_inner], q, tool)
        n = inner.shape[0]
        s = self._scale(x[None], n)[0]
        p = self.inner.positions(x[: self.n_inner], q, tool)
        col = ALPHA_UNIT * self.delta_t(n)[:, None] * (p - self.origin)
        return np.concatenate([s[:, None, None] * inner, col[:, :, None]], axis=2)

    def joint_jacobian(self, x, q, tool=None):
        x = np.asarray(x, float).reshape(-1)
        inner = self.inner.joint_jacobian(x[: self.n_inner], q, tool)
        return self._scale(x[None], inner.shape[0])[0][:, None, None] * inner

    def error_table(self, x):
        return self.inner.error_table(np.asarray(x, float).reshape(-1)[: self.n_inner])

    def world_terms(self, x) -> dict:
        return self.inner.world_terms(np.asarray(x, float).reshape(-1)[: self.n_inner])

    def arm_terms(self, x) -> dict:
        x = np.asarray(x, float).reshape(-1)
        inner = self.inner.arm_terms(x[: self.n_inner]) if hasattr(self.inner, "arm_terms") else {}
        return {**inner, "thermal_alpha_per_k": ALPHA_UNIT * float(x[-1]), "reference_temperature_c": self.reference_c}

    def describe(self) -> dict:
        out = super().describe()
        out["inner"] = self.inner.describe()
        out["thermal"] = {
            "form": "p = o + (1 + 1e-6 alpha (T - T0)) (p_model - o), o the nominal base's origin",
            "unit": "ppm per kelvin (1e-6 / K)",
            "reference_temperature_c": self.reference_c,
        }
        return out


def needs_rows(model) -> bool:
    """True for a model that must be bound to its rows' conditions (temperatures) before use."""
    return isinstance(model, ThermalModel)


__all__ = ["ALPHA_UNIT", "ThermalModel", "needs_rows"]
