"""Full-pose residual: position and orientation of a probe frame, whitened by the stated noise.

With orientation columns (models/orientation_columns.py) each row measures the probe frame M_n
(3, 3) beside its point p_n. The model predicts the frame

    R_n(x) = R0 R(r) F_n(e) R(w) T0                      (measurement frame <- probe)

F_n: the identification model's flange rotation (DH frame J in the robot base frame) at pose n,
(R0, r): the prior registration and the base correction of optim/frames.py (identity without
``--estimate base``), T0: the probe's orientation in the flange, a prior taken from the data
(``tool_rotation_prior``: the chordal mean of F_n^T R0^T M_n at the nominal arm), w (3,) rad its
correction, a parameter block ``tool_rx_rad, tool_ry_rad, tool_rz_rad`` after optim/frames.py's
blocks when ``--estimate tool`` (the tool is then a frame, not only a point). R(.) is the
project's Rz Ry Rx (models/transforms.py).

Residuals, both dimensionless (whitened), stacked as [3N positions; 3N orientations]:

    position:    (p_n(x) - p_n) / sigma_p,n               per axis of the measurement frame
    orientation: diag(1 / sigma_a,n) E_n^-1 phi_n,  phi_n = log(R_n(x) M_n^T)  (rotation vector, rad)

E_n (3, 3) maps Euler-angle increments at the measured angles to the rotation vector of the
frame's change (spatial), so E_n^-1 phi_n is the first-order difference of the Euler angles, and
its division by the per-angle sigma is exactly the whitening of the stated (independent) angle
noise to first order. That is for per-row sigma columns (per Euler angle, as a tracker reports
them); a stated orientation noise is per axis of the rotation (models/orientation_columns.py),
and its whitening is phi_n / sigma_a, E_n not needed. The Jacobian of phi is J_l^-1(phi) omega, omega the spatial angular
velocity of R_n with respect to each parameter; the model's omega comes from its position
Jacobian at the tool point and at three points one millimetre along the flange axes (a rigid
body: dp(t + f_k) - dp(t) = omega x f_k, so omega = 1/2 sum_k f_k x (dp(t + f_k) - dp(t))),
which works for every identification model, compliance included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.orientation_columns import FullPose
from calsim.models.transforms import rotation

TOOL_ROTATION_NAMES = ("tool_rx_rad", "tool_ry_rad", "tool_rz_rad")
TOOL_ROTATION_BOUND_RAD = 0.05  # search box of the probe's orientation correction (swarm identifiers)
GIMBAL_LIMIT = 1e-6  # |det E| below this: the Euler angles are at gimbal lock and their noise cannot whiten the frame
_SKEW = np.array([[[0, 0, 0], [0, 0, -1], [0, 1, 0]], [[0, 0, 1], [0, 0, 0], [-1, 0, 0]], [[0, -1, 0], [1, 0, 0], [0, 0, 0]]], float)
_AXES = {"x": 0, "y": 1, "z": 2}


def skew(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) the cross-product matrices [v]x."""
    return np.einsum("...k,kij->...ij", np.asarray(v, float), _SKEW)


def log_rotation(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 3) rotation vectors, rad (scipy's, for every angle up to pi)."""
    from scipy.spatial.transform import Rotation

    shape = rot.shape[:-2]
    return Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_rotvec().reshape(shape + (3,))


def inverse_left_jacobian(phi: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors -> (N, 3, 3) J_l^-1(phi): d log(exp(d) R) / d d at d = 0 for R = exp(phi)."""
    theta = np.linalg.norm(phi, axis=-1)
    k = skew(phi)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    coef = np.where(small, 1.0 / 12.0, (1.0 - t * np.sin(t) / (2.0 * (1.0 - np.cos(t)))) / t**2)
    return np.eye(3) - 0.5 * k + coef[:, None, None] * (k @ k)


def euler_rates(angles_rad: np.ndarray, convention: str) -> np.ndarray:
    """(N, 3) Euler angles -> (N, 3, 3) E: column i is the spatial rotation vector per unit of angle i.

    Intrinsic ``ABC``: R = R_A(a) R_B(b) R_C(c), columns e_A, R_A e_B, R_A R_B e_C.
    Extrinsic ``abc``: R = R_C(c) R_B(b) R_A(a), columns R_C R_B e_A, R_C e_B, e_C.
    """
    from scipy.spatial.transform import Rotation

    axes = [_AXES[c.lower()] for c in convention]
    eye = np.eye(3)
    n = len(angles_rad)
    turn = [Rotation.from_rotvec(eye[axes[i]] * angles_rad[:, i, None]).as_matrix() for i in range(3)]  # (N, 3, 3) each
    if convention.isupper():
        cols = [np.broadcast_to(eye[axes[0]], (n, 3)), turn[0] @ eye[axes[1]], turn[0] @ turn[1] @ eye[axes[2]]]
    else:
        cols = [turn[2] @ turn[1] @ eye[axes[0]], turn[2] @ eye[axes[1]], np.broadcast_to(eye[axes[2]], (n, 3))]
    return np.stack(cols, axis=2)


def rotation_rates(r: np.ndarray) -> np.ndarray:
    """(3,) r -> (3, 3): column i is vee(dR/dr_i R^T) for R = Rz Ry Rx (models/transforms.py)."""
    rx, ry, rz = (rotation(r * m) for m in np.eye(3))
    return np.stack([rz @ ry @ rx @ np.eye(3)[0], rz @ ry @ np.eye(3)[1], np.eye(3)[2]], axis=1)


def chordal_mean(rot: np.ndarray) -> np.ndarray:
    """(N, 3, 3) -> the rotation nearest their sum (Frobenius), by SVD."""
    u, _, vt = np.linalg.svd(rot.sum(axis=0))
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


@dataclass(frozen=True, eq=False)
class FullPoseTerms:
    """What the problem needs to predict and whiten the probe frames (shapes per row n)."""

    measured: np.ndarray  # (N, 3, 3) measured probe frames M_n, measurement frame <- probe
    position_weight: np.ndarray  # (N, 3) 1 / sigma per position axis, 1/mm
    rotation_weight: np.ndarray  # (N, 3, 3) diag(1 / sigma_a) E^-1, 1/rad
    tool_rotation: np.ndarray  # (3, 3) T0, the probe's orientation in DH frame J (the prior)
    estimate_tool: bool  # True: the correction w (3 parameters, TOOL_ROTATION_NAMES) is identified

    @property
    def n_extra(self) -> int:
        return 3 * self.estimate_tool

    @property
    def n(self) -> int:
        return len(self.measured)


def weights(pose: FullPose, where: str = "the data") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(measured frames (N, 3, 3), position weights (N, 3), orientation whitening (N, 3, 3)); gimbal lock is an InputError."""
    if np.any(~(pose.sigma_mm > 0)) or np.any(~(pose.sigma_rad > 0)):
        raise InputError(f"{where}: every sigma of a full-pose row must be above 0")
    if not pose.per_angle:  # a stated sigma per axis of the frame's rotation: no Euler rates, no gimbal lock
        return pose.rotations, 1.0 / pose.sigma_mm, np.eye(3) / pose.sigma_rad[:, :, None]
    rates = euler_rates(pose.angles_rad, pose.convention)
    det = np.abs(np.linalg.det(rates))
    if np.any(det < GIMBAL_LIMIT):
        row = int(np.argmin(det))
        raise InputError(f"{where}: row {row + 1}'s Euler angles ({pose.convention}) are at gimbal lock; their noise does not describe the frame")
    return pose.rotations, 1.0 / pose.sigma_mm, np.linalg.inv(rates) / pose.sigma_rad[:, :, None]


def tool_rotation_prior(flange: np.ndarray, prior_rotation: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """T0 (3, 3): the chordal mean of F_n^T R0^T M_n, the probe's orientation in the flange of the nominal arm."""
    return chordal_mean(np.einsum("nji,kj,nkl->nil", flange, prior_rotation, measured))


def terms_for(pose: FullPose, flange: np.ndarray, prior_rotation: np.ndarray, estimate_tool: bool, tool_rotation: np.ndarray | None = None,
              where: str = "the data") -> FullPoseTerms:
    """The terms of a dataset's full pose; ``tool_rotation`` None: the prior from these data (identification set)."""
    measured, wp, wr = weights(pose, where)
    t0 = tool_rotation_prior(flange, prior_rotation, measured) if tool_rotation is None else tool_rotation
    return FullPoseTerms(measured, wp, wr, t0, estimate_tool)


def predicted_rotations(terms: FullPoseTerms, flange: np.ndarray, base_rotation: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """(N, 3, 3) R_n = base_rotation F_n R(w) T0; base_rotation = R0 R(r) (3, 3)."""
    tool = terms.tool_rotation if w is None else rotation(w) @ terms.tool_rotation
    return base_rotation @ flange @ tool


def rotation_errors(terms: FullPoseTerms, predicted: np.ndarray) -> np.ndarray:
    """(N, 3) phi_n = log(R_n M_n^T), rad (measurement frame)."""
    return log_rotation(predicted @ np.swapaxes(terms.measured, 1, 2))


def whitened_rotation(terms: FullPoseTerms, phi: np.ndarray) -> np.ndarray:
    """(N, 3) the orientation residual diag(1/sigma_a) E^-1 phi."""
    return np.einsum("nij,nj->ni", terms.rotation_weight, phi)


def model_angular_jacobian(model, x_model: np.ndarray, poses, tool: np.ndarray, flange: np.ndarray) -> np.ndarray:
    """(N, 3, P_model) omega of the flange (robot base frame) per model parameter, from the position Jacobian.

    flange: (N, 3, 3) the flange rotations F_n at x_model, whose columns f_k are the lever arms.
    """
    at_tool = model.jacobian(x_model, poses, tool)
    out = np.zeros_like(at_tool)
    for k in range(3):
        # one point one millimetre along the flange axis k: dp(t + e_k) - dp(t) = omega x f_k
        shifted = model.jacobian(x_model, poses, tool + np.eye(3)[k])
        out += np.cross(flange[:, :, k][:, :, None], shifted - at_tool, axis=1)
    return 0.5 * out
