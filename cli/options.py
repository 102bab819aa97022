"""Parsing of option values shared by several commands (vectors, robots, error sets, noise)."""

from __future__ import annotations

import numpy as np

from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM, make_error_table
from calsim.models.exceptions import InputError
from calsim.models.robot import Robot, load_robot
from calsim.sim.noise import IsotropicNoise, NoiseModel, TrackerNoise

NOISE_MODELS = ("isotropic", "tracker")


def parse_vector(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what} must be {n} comma-separated numbers, got {text!r}") from None
    if len(values) != n or not all(np.isfinite(values)):
        raise InputError(f"{what} must be {n} comma-separated finite numbers, got {text!r}")
    return values


def robot_with_tool(robot: str, tool_offset: str | None) -> Robot:
    loaded = load_robot(robot)
    return loaded if tool_offset is None else loaded.with_tool(parse_vector(tool_offset, 3, "--tool-offset"))


def error_table(name: str, robot: Robot, error_seed: int, length_mm: float | None, angle_rad: float | None):
    rng = np.random.default_rng(error_seed)
    return make_error_table(
        name,
        robot.n_joints,
        rng=rng,
        length_mm=SEED_LENGTH_MM if length_mm is None else length_mm,
        angle_rad=SEED_ANGLE_RAD if angle_rad is None else angle_rad,
    )


def noise_model(model: str, sigma_mm: float | None) -> NoiseModel:
    if model not in NOISE_MODELS:
        raise InputError(f"unknown noise model {model!r}; choose from {', '.join(NOISE_MODELS)}")
    if model == "tracker":
        if sigma_mm not in (None, 0.0):
            raise InputError("--noise-mm sets isotropic noise; leave it out with --noise-model tracker")
        return TrackerNoise()
    if sigma_mm is not None and sigma_mm < 0:
        raise InputError(f"--noise-mm must be >= 0, got {sigma_mm}")
    return IsotropicNoise(0.0 if sigma_mm is None else sigma_mm)
