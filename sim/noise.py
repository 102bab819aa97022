"""Measurement noise models of a laser tracker, applied in the tracker's own frame.

A laser tracker measures range (interferometer / ADM) far better than direction (angle
encoders), so its error ellipsoid is a thin disc facing the instrument: ``radial`` sigma along
the line of sight, ``transverse`` sigma across it. Manufacturers quote a maximum permissible
error MPE = +-(A + B * range); we take sigma = MPE / 2 (MPE read as a 2-sigma bound).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.files.exceptions import InputError


@dataclass(frozen=True)
class IsotropicNoise:
    sigma_mm: float = 0.0  # per-axis standard deviation

    def __post_init__(self):
        if not (np.isfinite(self.sigma_mm) and self.sigma_mm >= 0):
            raise InputError(f"noise sigma must be a finite number >= 0 mm, got {self.sigma_mm}")

    def sigmas(self, points_tracker_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(radial, transverse) sigma per point, mm."""
        s = np.full(len(points_tracker_mm), self.sigma_mm)
        return s, s

    def describe(self) -> dict:
        return {"model": "isotropic", "sigma_mm": self.sigma_mm}


@dataclass(frozen=True)
class TrackerNoise:
    # Leica AT9xx-class figures, MPE = A + B * range
    transverse_a_um: float = 15.0  # angular (transverse) MPE, constant part
    transverse_b_um_per_m: float = 6.0  # ... and per metre of range
    radial_a_um: float = 10.0  # distance (radial) MPE, constant part
    radial_b_um_per_m: float = 0.3

    def __post_init__(self):
        values = (self.transverse_a_um, self.transverse_b_um_per_m, self.radial_a_um, self.radial_b_um_per_m)
        if not all(np.isfinite(v) and v >= 0 for v in values):
            raise InputError("tracker noise coefficients must be finite and >= 0")

    def sigmas(self, points_tracker_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        range_m = np.linalg.norm(points_tracker_mm, axis=1) * 1e-3
        radial = (self.radial_a_um + self.radial_b_um_per_m * range_m) * 1e-3 / 2.0
        transverse = (self.transverse_a_um + self.transverse_b_um_per_m * range_m) * 1e-3 / 2.0
        return radial, transverse

    def describe(self) -> dict:
        return {
            "model": "tracker",
            "transverse_a_um": self.transverse_a_um,
            "transverse_b_um_per_m": self.transverse_b_um_per_m,
            "radial_a_um": self.radial_a_um,
            "radial_b_um_per_m": self.radial_b_um_per_m,
        }


NoiseModel = IsotropicNoise | TrackerNoise
NOISE_MODELS = {"isotropic": IsotropicNoise, "tracker": TrackerNoise}


def noise_model(model: str | None = None, sigma_mm: float | None = None) -> NoiseModel:
    """The one rule of every measuring command and study: a sigma means isotropic noise of that
    sigma per axis, mm (0: noise-free); no sigma means the laser-tracker model."""
    if model is None:
        model = "tracker" if sigma_mm is None else "isotropic"
    if model not in NOISE_MODELS:
        raise InputError(f"unknown noise model {model!r}; choose from {', '.join(NOISE_MODELS)}")
    if model == "tracker":
        if sigma_mm not in (None, 0.0):
            raise InputError("--noise-mm sets isotropic noise; leave it out with --noise-model tracker")
        return TrackerNoise()
    if sigma_mm is None:
        raise InputError("--noise-model isotropic needs --noise-mm SIGMA")
    if not (np.isfinite(sigma_mm) and sigma_mm >= 0):
        raise InputError(f"--noise-mm must be a finite number >= 0, got {sigma_mm}")
    return IsotropicNoise(float(sigma_mm))


def sample_noise(model: NoiseModel, points_tracker_mm: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) noise vectors in the tracker frame for points given in that frame (mm).

    With g ~ N(0, I): e = s_t g + (s_r - s_t)(u . g) u has sigma s_r along the sight line u and
    s_t in each direction across it. Three normal draws per point, whatever the model, so the
    random stream does not depend on the model chosen.
    """
    g = rng.standard_normal(points_tracker_mm.shape)
    radial, transverse = model.sigmas(points_tracker_mm)
    u = points_tracker_mm / np.linalg.norm(points_tracker_mm, axis=1, keepdims=True)
    along = np.sum(u * g, axis=1, keepdims=True) * u
    return transverse[:, None] * g + (radial - transverse)[:, None] * along
