"""Gross measurement errors of a laser tracker: a beam break, a reseated SMR, a pose read while
the arm was still settling.

A fraction of the poses gets a displacement of a few millimetres in a uniformly random
direction, on top of the ordinary noise. The draws come from their own random stream (a third
child of the campaign seed), so a campaign without outliers is unchanged byte for byte and the
same seed with and without outliers shares poses and noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from calsim.files.exceptions import InputError

MAX_FRACTION = 0.5  # beyond half the data no estimator can tell outliers from inliers
DEFAULT_SIZE_MM = (2.0, 5.0)


@dataclass(frozen=True)
class GrossErrors:
    fraction: float  # share of poses hit, in [0, 0.5]
    size_mm: tuple[float, float] = DEFAULT_SIZE_MM  # displacement length, uniform in [low, high], mm

    def __post_init__(self):
        low, high = self.size_mm
        if not (math.isfinite(self.fraction) and 0.0 <= self.fraction <= MAX_FRACTION):
            raise InputError(f"outlier fraction must be in [0, {MAX_FRACTION}], got {self.fraction:g}")
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
            raise InputError(f"outlier size must be a positive length or range low-high in mm, got {low:g}-{high:g}")

    @classmethod
    def parse(cls, text: str) -> GrossErrors:
        """``FRACTION[:SIZE_MM]`` with SIZE_MM one length or a range ``LOW-HIGH``: 0.05, 0.05:3, 0.05:2-5."""
        head, _, size = str(text).partition(":")
        try:
            fraction = float(head)
            low, _, high = size.partition("-") if size else ("", "", "")
            bounds = (float(low), float(high or low)) if size else DEFAULT_SIZE_MM
        except ValueError:
            raise InputError(f"--outliers must be FRACTION[:SIZE_MM] (e.g. 0.05 or 0.05:2-5), got {text!r}") from None
        return cls(fraction, bounds)

    def count(self, n: int) -> int:
        """Poses hit out of n: the fraction rounded half up."""
        return int(math.floor(self.fraction * n + 0.5))

    def apply(self, points_mm: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(points with gross errors (N, 3) mm, sorted row indices hit (k,))."""
        n = len(points_mm)
        rows = np.sort(rng.choice(n, size=self.count(n), replace=False))
        direction = rng.standard_normal((len(rows), 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        length = rng.uniform(self.size_mm[0], self.size_mm[1], len(rows))
        out = np.array(points_mm, dtype=float)
        out[rows] += direction * length[:, None]
        return out, rows

    def describe(self, rows: np.ndarray) -> dict:
        """Sidecar entry: the model and the rows hit (0-based data rows)."""
        return {"fraction": self.fraction, "size_mm": list(self.size_mm), "rows": [int(r) for r in rows]}


def outlier_rng(seed: int) -> np.random.Generator:
    """The campaign's third stream (poses and noise are the first two, sim/campaign.py)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))
