"""A thermal drift of the measured arm over a campaign: its lengths follow the room temperature.

The room warms (or cools) linearly from ``start_c`` to ``end_c`` over the poses in the order they
are measured; the arm expands about its mounting point, the origin of its nominal base B (the
robot base frame's origin for the presets), by 1 + 1e-6 alpha (T - T_ref):

    p(T) = o + (1 + 1e-6 alpha (T - T_ref)) (p - o),    T_ref = (start_c + end_c) / 2

p the world's target (its geometric errors and joint effects included) at T_ref, the campaign's
mean temperature, so the world described in the sidecar is the arm at T_ref. The tracker is
not part of the arm: noise is added to the drifted point. The dataset records each row's
temperature (``Dataset.temperature_c``, written as the ``temperature_c`` column): the input
of the ``+thermal`` model (optim/idmodels/thermal.py), which has exactly this form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from calsim.files.exceptions import InputError

MAX_ALPHA_PPM_PER_K = 100.0  # ten times aluminium's expansion: no arm's
MAX_SWING_C = 100.0  # temperature change over a campaign, K


@dataclass(frozen=True)
class ThermalDrift:
    alpha_ppm_per_k: float  # linear expansion coefficient of the whole arm, 1e-6 / K
    start_c: float  # room temperature at the first pose, deg C
    end_c: float  # at the last pose, deg C

    def __post_init__(self):
        values = (self.alpha_ppm_per_k, self.start_c, self.end_c)
        if not all(math.isfinite(v) for v in values):
            raise InputError("--thermal-drift: alpha and temperatures must be finite numbers")
        if abs(self.alpha_ppm_per_k) > MAX_ALPHA_PPM_PER_K or abs(self.end_c - self.start_c) > MAX_SWING_C or max(abs(self.start_c), abs(self.end_c)) > 200:
            raise InputError(f"--thermal-drift: alpha within +-{MAX_ALPHA_PPM_PER_K:g} ppm/K, a swing of at most {MAX_SWING_C:g} K, temperatures within +-200 deg C")

    @classmethod
    def parse(cls, text: str) -> ThermalDrift:
        """``ALPHA_PPM_PER_K:START_C:END_C``, e.g. ``12:20:24`` (steel, a room warming from 20 to 24 deg C)."""
        try:
            alpha, start, end = (float(v) for v in str(text).split(":"))
        except ValueError:
            raise InputError(f"--thermal-drift is ALPHA_PPM_PER_K:START_C:END_C (e.g. 12:20:24), got {text!r}") from None
        return cls(alpha, start, end)

    @property
    def reference_c(self) -> float:
        return 0.5 * (self.start_c + self.end_c)

    def temperatures(self, n: int) -> np.ndarray:
        """(n,) each pose's temperature, deg C, in measuring order."""
        return np.linspace(self.start_c, self.end_c, n) if n > 1 else np.full(n, self.reference_c)

    def drifted(self, points_mm: np.ndarray, origin_mm: np.ndarray) -> np.ndarray:
        """(N, 3) the points (robot base frame, mm) of the arm at each pose's temperature."""
        points_mm = np.asarray(points_mm, float)
        scale = 1.0 + 1e-6 * self.alpha_ppm_per_k * (self.temperatures(len(points_mm)) - self.reference_c)
        return origin_mm + scale[:, None] * (points_mm - origin_mm)

    def describe(self) -> dict:
        return {
            "form": "p(T) = o + (1 + 1e-6 alpha (T - T_ref)) (p - o), o the nominal base's origin, T linear over the poses",
            "alpha_ppm_per_k": self.alpha_ppm_per_k,
            "start_c": self.start_c,
            "end_c": self.end_c,
            "reference_c": self.reference_c,
        }
