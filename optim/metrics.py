"""Accuracy figures: position-error statistics and validation on held-out poses."""

from __future__ import annotations

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.models.robot import Robot


def error_stats(errors_mm: np.ndarray) -> dict:
    """Mean / RMS / max of per-pose position errors (N,), mm; ``fitness_mm`` is seed eq. (1)."""
    e = np.asarray(errors_mm, float)
    return {
        "n": int(e.size),
        "fitness_mm": float(e.sum()),
        "mean_mm": float(e.mean()),
        "rms_mm": float(np.sqrt(np.mean(e**2))),
        "max_mm": float(e.max()),
    }


def _poses(robot: Robot, dataset: Dataset) -> kinematics.PoseSet:
    return kinematics.prepare_poses(robot, dataset.q, dataset.targets_mm)  # several targets: each row's own


def position_errors(robot: Robot, x_full: np.ndarray, dataset: Dataset) -> np.ndarray:
    """(N,) |model(x) - measured| per pose of a dataset, mm."""
    return np.linalg.norm(kinematics.positions(robot, x_full, _poses(robot, dataset)) - dataset.points_mm, axis=1)


def residual_vectors(robot: Robot, x_full: np.ndarray, dataset: Dataset) -> np.ndarray:
    """(N, 3) measured minus model, mm (x, y, z error per pose as in the seed's Figs. 4-5)."""
    return dataset.points_mm - kinematics.positions(robot, x_full, _poses(robot, dataset))


def recorded_truth(dataset: Dataset) -> np.ndarray | None:
    """(N, 3) the sidecar's ``true_points_mm``: where an arm with joint effects really put its targets, mm.

    A simulation with compliance, backlash, gear error or encoder steps records them
    (sim/campaign.py), since the rigid true world alone does not say where such an arm is.
    None when the sidecar has none; InputError when they do not fit the dataset.
    """
    points = dataset.meta.get("true_points_mm")
    if points is None:
        return None
    try:
        array = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.shape != (dataset.n, 3) or not np.all(np.isfinite(array)):
        raise InputError(f"sidecar true_points_mm must be {dataset.n} rows of 3 finite numbers (mm), one per measured point")
    return array


def true_positions(robot: Robot, dataset: Dataset) -> np.ndarray | None:
    """(N, 3) true target positions of simulated data, robot base frame, mm (sidecar truth), else None.

    With joint effects these are the recorded ``true_points_mm``, what the arm really did."""
    recorded = recorded_truth(dataset)
    if recorded is not None:
        return recorded
    table = dataset.true_error_table
    if table is not None:
        return kinematics.positions(robot, table.reshape(-1), dataset.q)
    if dataset.meta.get("true_world") is not None:  # a world no error table holds (docs/world.md)
        return dataset.true_world(robot).target_positions(dataset.q)
    return None


def truth_errors(robot: Robot, x_full: np.ndarray, dataset: Dataset) -> np.ndarray | None:
    """(N,) |model(x) - true position| for simulated data (sidecar has the truth), else None.

    This is the figure the noise floor in docs/design.md refers to: it leaves out the validation
    set's own measurement noise.
    """
    table = dataset.true_error_table
    poses = _poses(robot, dataset)
    recorded = recorded_truth(dataset)
    if recorded is not None:  # joint effects: the recorded noise-free positions, not the rigid world
        truth = recorded
    elif table is not None:
        truth = kinematics.positions(robot, table.reshape(-1), poses)
    elif dataset.meta.get("true_world") is not None:  # a world no error table holds (docs/world.md)
        flange = dataset.true_world(robot).frames(dataset.q)[:, -1]
        targets = robot.tool if dataset.targets_mm is None else dataset.targets_mm  # several targets: each row's own
        truth = np.einsum("nij,nj->ni", flange[:, :3, :3], np.broadcast_to(targets, (dataset.n, 3))) + flange[:, :3, 3]
    else:
        return None
    return np.linalg.norm(kinematics.positions(robot, x_full, poses) - truth, axis=1)


def validation_report(robot: Robot, x_full: np.ndarray, dataset: Dataset) -> dict:
    stats = error_stats(position_errors(robot, x_full, dataset))
    stats.pop("fitness_mm")
    truth = truth_errors(robot, x_full, dataset)
    if truth is not None:
        t = error_stats(truth)
        stats["truth"] = {"mean_mm": t["mean_mm"], "rms_mm": t["rms_mm"], "max_mm": t["max_mm"]}
    return stats
