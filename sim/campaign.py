"""One simulated measurement campaign: sample poses, measure them, package a Dataset."""

from __future__ import annotations

import dataclasses

import numpy as np

from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import Robot
from calsim.models.world import World, as_world

from .joint_effects import JointEffects
from .noise import NoiseModel, sample_noise
from .outliers import GrossErrors, outlier_rng
from .thermal import ThermalDrift
from .defaults import DEFAULT_POOL  # noqa: F401  (candidate poses of a pose selection; a plain value there, for the help)
from .poses import DEFAULT_MARGIN_DEG, sample_poses
from .tracker import TrackerPlacement, VirtualTracker


def campaign_rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent streams for poses and for noise, so noise-free and noisy runs share poses."""
    pose_seq, noise_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(pose_seq), np.random.default_rng(noise_seq)


def simulate(
    actual: Robot | World,
    error_table: np.ndarray | None = None,
    n_poses: int | None = None,
    *,
    noise: NoiseModel,
    seed: int,
    placement: TrackerPlacement = TrackerPlacement(),
    margin_deg: float = DEFAULT_MARGIN_DEG,
    q_deg: np.ndarray | None = None,
    extra_meta: dict | None = None,
    effects: JointEffects | None = None,
    outliers: GrossErrors | None = None,
    targets_mm: np.ndarray | None = None,
    orientation_noise_deg: float | None = None,
    thermal: ThermalDrift | None = None,
) -> Dataset:
    """Measure ``n_poses`` random collision-free poses (or the given ``q_deg``) of the actual arm.

    actual: the World measured (then no error_table: ``simulate(world, n_poses=20, ...)``), or a
    nominal Robot with an error table (J, 4) for the DH-only world (the old form). n_poses is
    needed unless q_deg is given.

    With non-geometric ``effects`` the arm is measured where it really is (sagged, behind its
    backlash) while the dataset records what the encoders report; ``q_deg`` are then the
    motor-side angles. Without them the recorded angles are exactly those measured at.
    ``outliers``: gross errors added to a fraction of the measurements (sim/outliers.py).
    ``targets_mm``: (K, 3) offsets in DH frame J of K >= 2 targets measured at every pose (instead
    of the robot's tool offset); the dataset then has one row per (pose, target), pose-major.
    With active effects the sidecar also holds ``true_points_mm`` (N, 3): the noise-free target
    positions of the arm with its effects, robot base frame, mm (the truth of optim/metrics.py).
    ``orientation_noise_deg``: opt-in full-pose rows (``Dataset.pose``): the target site's frame
    read as intrinsic XYZ Euler angles with Gaussian noise of this sigma per angle, from a stream
    of its own (positions and every other output are unchanged); isotropic position noise only.
    ``thermal``: the arm's lengths drift with a room temperature ramp over the poses (sim/thermal.py);
    the dataset then carries each row's temperature.
    """
    world = as_world(actual, error_table)
    robot = world.robot
    tracker = VirtualTracker(world, placement=placement, noise=noise)
    pose_rng, noise_rng = campaign_rngs(seed)
    if q_deg is None:
        if n_poses is None:
            raise ValueError("simulate needs n_poses or q_deg")
        q_deg = sample_poses(tracker, n_poses, pose_rng, margin_deg=margin_deg)
    if effects is None or not effects.active:
        recorded_deg, link_rad = np.asarray(q_deg, dtype=float), robot.q_from_file(q_deg)
    else:
        recorded_deg, link_rad = effects.realise(world, None, q_deg)
    if thermal is not None:
        if targets_mm is not None:
            raise InputError("--thermal-drift measures one target per pose; drop --targets")
        points = _measure_drifted(tracker, thermal, link_rad, noise_rng)
    elif targets_mm is None:
        points = tracker.measure(link_rad, noise_rng)
    else:
        targets_mm = _check_targets(targets_mm)
        recorded_deg, points = np.repeat(recorded_deg, len(targets_mm), axis=0), _measure_targets(tracker, targets_mm, link_rad, noise_rng)
    truth = None
    if effects is not None and effects.active:  # where the arm really is, noise-free: the rigid world alone misses the effects
        truth = true_points(world, link_rad, targets_mm)
    hit = None
    if outliers is not None and outliers.fraction > 0:
        points, hit = outliers.apply(points, outlier_rng(seed))
    meta = {
        "robot": robot.source or robot.name,
        **({"tool_offset_mm": list(robot.tool_offset_mm)} if targets_mm is None else {"tool_offsets_mm": targets_mm.tolist()}),
        "noise": noise.describe(),
        "seed": seed,
        "tracker": placement.describe(),
        **({"true_error_table": world.dh_errors.tolist()} if world.is_dh_only else {}),
        "true_world": world.describe(),
        **({"joint_effects": effects.describe()} if effects is not None and effects.active else {}),
        **({"true_points_mm": truth.tolist()} if truth is not None else {}),
        **({"outliers": outliers.describe(hit)} if hit is not None else {}),
        **({"thermal_drift": thermal.describe()} if thermal is not None else {}),
        **(extra_meta or {}),
        **({"joint_units": list(robot.joint_units)} if robot.has_prismatic else {}),
    }
    pose = None if orientation_noise_deg is None else _full_pose(tracker, noise, link_rad, seed, orientation_noise_deg, targets_mm)
    return Dataset(recorded_deg, points, meta, pose=pose, temperature_c=None if thermal is None else thermal.temperatures(len(points)))


def _full_pose(tracker: VirtualTracker, noise: NoiseModel, link_rad: np.ndarray, seed: int, sigma_deg: float, targets_mm):
    """Measured probe orientations (intrinsic XYZ, noisy) and the six sigmas of each row."""
    from scipy.spatial.transform import Rotation

    from calsim.models.orientation_columns import FullPose

    sigma_mm = noise.describe().get("sigma_mm")
    if targets_mm is not None or noise.describe().get("model") != "isotropic" or not sigma_mm or not sigma_deg > 0:
        raise ValueError("full-pose rows need one target, isotropic position noise above 0 and an orientation sigma above 0")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,)))  # a third stream: the first two stay as they were
    angles = Rotation.from_matrix(tracker.target_frames(link_rad)).as_euler("XYZ")
    sigma = np.radians(sigma_deg)
    angles = angles + sigma * rng.standard_normal(angles.shape)
    n = len(angles)
    return FullPose(angles, "XYZ", np.full((n, 3), float(sigma_mm)), np.full((n, 3), sigma))


def true_points(world: World, link_rad: np.ndarray, targets_mm: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) noise-free target positions in the robot base frame, mm, at link-side angles (M, J) rad.

    ``targets_mm``: None for the robot's tool (N = M), else (K, 3) offsets in DH frame J
    (N = M K rows, pose-major, as ``simulate`` orders them).
    """
    flange = world.frames(link_rad)[:, -1]
    targets = world.robot.tool[None] if targets_mm is None else np.asarray(targets_mm, float)
    points = np.einsum("mij,kj->mki", flange[:, :3, :3], targets) + flange[:, None, :3, 3]
    return points.reshape(-1, 3)


def _measure_drifted(tracker: VirtualTracker, thermal: ThermalDrift, q_rad: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) measured base-frame positions of the drifting arm, mm: drift on the true point, then noise."""
    place = tracker.placement
    true_base = place.to_base(tracker.target_in_tracker(q_rad))
    local = place.to_tracker(thermal.drifted(true_base, np.asarray(tracker.robot.base, float)[:3, 3]))
    return tracker.assumed_placement.to_base(local + sample_noise(tracker.noise, local, rng))


def _check_targets(targets_mm) -> np.ndarray:
    targets = np.asarray(targets_mm, dtype=float)
    if targets.ndim != 2 or targets.shape[1] != 3 or len(targets) < 2 or not np.all(np.isfinite(targets)):
        raise InputError(f"several targets must be K >= 2 offsets of three finite numbers (mm), got shape {targets.shape}")
    return targets


def _measure_targets(tracker: VirtualTracker, targets_mm: np.ndarray, q_rad: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N K, 3) measured base-frame positions of every target at every pose, pose-major, noise included."""
    local = np.empty((len(q_rad), len(targets_mm), 3))
    for k, offset in enumerate(targets_mm):
        world = dataclasses.replace(tracker.world, robot=tracker.robot.with_tool(offset))
        one = VirtualTracker(world, placement=tracker.placement, noise=tracker.noise, assumed_placement=tracker.assumed_placement)
        local[:, k] = one.target_in_tracker(q_rad)
    local = local.reshape(-1, 3)
    return tracker.assumed_placement.to_base(local + sample_noise(tracker.noise, local, rng))




def candidate_pool(arm: Robot, n: int, seed: int, margin_deg: float = DEFAULT_MARGIN_DEG) -> np.ndarray:
    """(n, J) random collision-free poses, degrees: the pose stream of ``simulate --seed``.

    Collisions are checked on the nominal arm: the errors move links by a fraction of a mm.
    """
    if n < 1:
        raise InputError(f"--from must be at least 1 candidate pose, got {n}")
    tracker = VirtualTracker(arm, np.zeros((arm.n_joints, 4)))
    return sample_poses(tracker, n, campaign_rngs(seed)[0], margin_deg=margin_deg)
