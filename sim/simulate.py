"""One simulated measurement campaign: sample poses, measure them, package a Dataset."""

from __future__ import annotations

import numpy as np

from calsim.models.dataset import Dataset
from calsim.models.robot import Robot

from .noise import NoiseModel
from .poses import DEFAULT_MARGIN_DEG, sample_poses
from .tracker import TrackerPlacement, VirtualTracker


def campaign_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent streams for poses and for noise, so noise-free and noisy runs share poses."""
    pose_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(pose_seq), np.random.default_rng(noise_seq)


def simulate(
    robot: Robot,
    error_table: np.ndarray,
    n_poses: int,
    *,
    noise: NoiseModel,
    seed: int,
    placement: TrackerPlacement = TrackerPlacement(),
    margin_deg: float = DEFAULT_MARGIN_DEG,
    q_deg: np.ndarray | None = None,
    extra_meta: dict | None = None,
) -> Dataset:
    """Measure ``n_poses`` random collision-free poses (or the given ``q_deg``) of the actual arm."""
    tracker = VirtualTracker(robot, error_table, placement=placement, noise=noise)
    pose_rng, noise_rng = campaign_rngs(seed)
    if q_deg is None:
        q_deg = sample_poses(tracker, n_poses, pose_rng, margin_deg=margin_deg)
    points = tracker.measure(np.radians(q_deg), noise_rng)
    meta = {
        "robot": robot.source or robot.name,
        "tool_offset_mm": list(robot.tool_offset_mm),
        "noise": noise.describe(),
        "seed": seed,
        "tracker": placement.describe(),
        "true_error_table": np.asarray(error_table, dtype=float).reshape(-1, 4).tolist(),
        **(extra_meta or {}),
    }
    return Dataset(np.asarray(q_deg, dtype=float), points, meta)
