"""Pose sampling: uniform joint configurations inside the limits, free of collisions."""

from __future__ import annotations

import numpy as np

from calsim.files.exceptions import InputError

from .defaults import DEFAULT_MARGIN_DEG  # a plain value there, for the help
from .tracker import VirtualTracker, check_margin, joint_margin

BATCH = 256  # candidates drawn per round; the accepted sequence depends only on the rng
MAX_CANDIDATES_PER_POSE = 200


def sample_poses(
    tracker: VirtualTracker,
    n: int,
    rng: np.random.Generator,
    *,
    margin_deg: float = DEFAULT_MARGIN_DEG,
) -> np.ndarray:
    """(n, J) joint variables in degrees, uniform in [min + margin, max - margin], collision-free.

    Degrees because that is what the dataset files hold; the caller measures at exactly these
    values converted to rad, so a written dataset reproduces the measurement. A prismatic joint's
    values are mm, uniform inside its travel, its margin ``margin_deg`` read as mm.
    """
    if n < 1:
        raise InputError(f"pose count must be at least 1, got {n}")
    robot = tracker.robot
    margin = joint_margin(robot, margin_deg)
    check_margin(robot, margin)
    low = robot.q_to_file(robot.limits[:, 0] + margin)
    high = robot.q_to_file(robot.limits[:, 1] - margin)
    accepted: list[np.ndarray] = []
    budget = MAX_CANDIDATES_PER_POSE * n + 1000
    tried = 0
    while len(accepted) < n:
        if tried >= budget:
            raise InputError(
                f"found only {len(accepted)} collision-free poses of {n} requested in {tried} tries; "
                "widen the joint ranges or lower the margin"
            )
        for q_deg in rng.uniform(low, high, size=(BATCH, robot.n_joints)):
            tried += 1
            if not tracker.in_collision(robot.q_from_file(q_deg)):
                accepted.append(q_deg)
                if len(accepted) == n:
                    break
    return np.array(accepted)
