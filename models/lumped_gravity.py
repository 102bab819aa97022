"""The lumped gravity regressor Phi(q) of the ``+gravity`` model (optim/idmodels/gravity.py, the theory).

Here, in models/, because the calibrated arm (models/calibrated.py) evaluates the same sag
q_link = q - 1e-6 Phi(q) theta when it exports a +gravity calibration; Phi uses the nominal
geometry only (models/kinematics.py), z up, g_hat = (0, 0, -1) in the robot base frame.
"""

from __future__ import annotations

import numpy as np

from . import kinematics
from .robot import Robot

G_UNIT = 1e-6  # rad per parameter unit (urad)
TERMS = ("m", "mx", "my", "mz")


def parameter_layout(n_joints: int) -> tuple[tuple[int, int, int], ...]:
    """(joint i, link j, term k) of each lumped parameter, 0-based, joint-major: j >= i, k in 0..3."""
    return tuple((i, j, k) for i in range(n_joints) for j in range(i, n_joints) for k in range(4))


def gravity_regressor(robot: Robot, q_rad: np.ndarray) -> np.ndarray:
    """(N, J, M) Phi: d g_i / d theta per joint i, nominal geometry (m for mass terms, 1 for moment terms).

    Rows of prismatic joints are zero: their terms are unobservable and the identifiability
    analysis drops them (a slide carries a force, not a torque)."""
    q = np.atleast_2d(np.asarray(q_rad, float))
    f = kinematics.frames(robot, np.zeros(robot.n_params), q)  # (N, J+1, 4, 4)
    rot, org = f[:, 1:, :3, :3], f[:, 1:, :3, 3]  # link frames 1..J
    axis, origin = kinematics.joint_axes(robot, f)  # (N, J, 3)
    g_hat = np.array([0.0, 0.0, -1.0])
    layout = parameter_layout(robot.n_joints)
    out = np.zeros((q.shape[0], robot.n_joints, len(layout)))
    for m, (i, j, k) in enumerate(layout):
        if robot.prismatic[i]:  # a slide is rigid in the gravity models, as in +compliance (docs/models.md)
            continue
        arm = (org[:, j] - origin[:, i]) * 1e-3 if k == 0 else rot[:, j, :, k - 1]
        out[:, i, m] = -np.einsum("nk,nk->n", axis[:, i], np.cross(arm, g_hat))
    return out
