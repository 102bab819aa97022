"""How much of each joint's range the identification data cover, and which models that rules out of --model auto.

Cross-validation on the identification poses scores a model where the data are; it cannot see what
the model does beyond them. For the geometric models and the mass-based compliance that matters
little: their form is fixed by the arm's kinematics and physics. The data-driven joint terms are
different: ``+harmonics`` (a sin q + b cos q + ... per joint) and the lumped ``+gravity``
products are free functions of the joint angles, fitted over the range the poses happened to
sweep, and extrapolated outside it. Measured on the IPA UR10 (docs/real-data.md): fitted on
session B (wrist 1 swept -245..3 deg, wrist 3 +-62 deg of +-360 deg), cross-validation within B
ranks dh+harmonics and dh+gravity above dh+compliance (0.383 / 0.406 against 0.415 mm), and
re-registered on session A, whose wrists sweep their whole turn, they hold out at 1.7 / 1.3 mm
against 0.52 mm for dh+compliance.

So ``--model auto`` considers those terms only when the identification poses cover at least
COVERAGE of every revolute joint's range (the robot file's limits); a named ``--model`` is always
fitted as asked.
"""

from __future__ import annotations

import numpy as np

from .idmodels import GRAVITY, HARMONICS

COVERAGE = 0.8  # fraction of a revolute joint's range the identification poses must span
DATA_DRIVEN = (GRAVITY, HARMONICS)  # modifiers that are free functions of the joint angles (optim/idmodels)


def joint_coverage(robot, dataset) -> np.ndarray:
    """(J,) span of the identification poses over each joint's range (max - min of q over the limits); NaN for a slide."""
    q = np.asarray(dataset.q, float)
    low, high = robot.limits.T
    span = (q.max(axis=0) - q.min(axis=0)) if len(q) else np.zeros(robot.n_joints)
    width = np.where(high > low, high - low, np.inf)
    return np.where(robot.prismatic, np.nan, np.minimum(span / width, 1.0))


def left_out_reason(robot, dataset) -> str | None:
    """Why --model auto leaves the data-driven joint terms out, or None when every revolute joint is covered."""
    covered = joint_coverage(robot, dataset)
    short = [(k, c) for k, c in enumerate(covered) if np.isfinite(c) and c < COVERAGE]
    if not short:
        return None
    joints = ", ".join(f"joint {k + 1} {100 * c:.0f} %" for k, c in short)
    return (f"+gravity and +harmonics left out: the poses cover less than {100 * COVERAGE:.0f} % of some joint ranges ({joints}), "
            "where these free joint functions would be extrapolated; name them with --model to fit them anyway")


def is_data_driven(name: str) -> bool:
    """A model name with a data-driven joint term (+gravity, +harmonics)."""
    return any(f"+{term}" in name for term in DATA_DRIVEN)
