"""An independent position model of the IPA UR10 campaign for the tests: numpy DH + scipy least squares.

Written from the data README's standard DH table of the UR10 (CB3), not from calsim's kinematics:
p = R_base FK(q) p_tool + t_base, all in mm; the registration (base 6, tool 3) is solved by
``scipy.optimize.least_squares`` from a Kabsch start. Used by tests/test_ur10_data.py.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

A_MM = np.array([0.0, -612.0, -572.3, 0.0, 0.0, 0.0])
D_MM = np.array([127.3, 0.0, 0.0, 163.941, 115.7, 92.2])
ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])


def flange(q: np.ndarray, da=0.0, dd=0.0, dalpha=0.0, dtheta=0.0) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 3) rotations and (N, 3) positions (mm) of the DH flange for joint angles q (N, 6) rad."""
    n = len(q)
    rot, pos = np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), np.zeros((n, 3))
    a, d, al = A_MM + da, D_MM + dd, ALPHA + dalpha
    for j in range(6):
        th = q[:, j] + (dtheta[j] if np.ndim(dtheta) else dtheta)
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al[j]), np.sin(al[j])
        link = np.zeros((n, 3, 3))
        link[:, 0, 0], link[:, 0, 1], link[:, 0, 2] = ct, -st * ca, st * sa
        link[:, 1, 0], link[:, 1, 1], link[:, 1, 2] = st, ct * ca, -ct * sa
        link[:, 2, 1], link[:, 2, 2] = sa, ca
        offset = np.stack([a[j] * ct, a[j] * st, np.full(n, d[j])], axis=1)
        pos = pos + np.einsum("nij,nj->ni", rot, offset)
        rot = rot @ link
    return rot, pos


def _predict(x, q, geometry=None):
    rot, pos = flange(q, **(geometry or {}))
    base = Rotation.from_rotvec(x[:3])
    return base.apply(np.einsum("nij,j->ni", rot, x[6:9]) + pos) + x[3:6]


def register(q: np.ndarray, points: np.ndarray, geometry=None) -> tuple[np.ndarray, float]:
    """Base (rotation vector rad, translation mm) and tool (mm, flange frame) by least squares, and the fit's RMS (mm).

    q (N, 6) rad, points (N, 3) mm in the tracker frame."""
    _, pos = flange(q, **(geometry or {}))
    pc, mc = pos.mean(0), points.mean(0)
    u, _, vt = np.linalg.svd((points - mc).T @ (pos - pc))
    r = u @ np.diag([1, 1, np.linalg.det(u @ vt)]) @ vt  # Kabsch: points ~ r pos + t
    x0 = np.concatenate([Rotation.from_matrix(r).as_rotvec(), mc - r @ pc, [0.0, 0.0, 100.0]])
    fit = least_squares(lambda x: (_predict(x, q, geometry) - points).ravel(), x0, method="lm", xtol=1e-12, ftol=1e-12)
    errors = np.linalg.norm(_predict(fit.x, q, geometry) - points, axis=1)
    return fit.x, float(np.sqrt(np.mean(errors**2)))


# Held at nominal in the full fit, each explained by another parameter (so the least squares are well posed):
# d1 by the base height, theta1 by the base's turn about z, d3 and d4 by d2 (joints 2-4 are parallel),
# d5, theta5 and the whole last link by the tool point (a point, not a frame, is measured).
FIXED = {"dd": (0, 2, 3, 4, 5), "dtheta": (0, 4, 5), "da": (5,), "dalpha": (5,)}
FREE = {name: [j for j in range(6) if j not in FIXED.get(name, ())] for name in ("da", "dd", "dalpha", "dtheta")}


def full_dh(q: np.ndarray, points: np.ndarray) -> tuple[dict, np.ndarray]:
    """The DH errors (but FIXED) with base and tool, least squares from the registration: (geometry errors, registration x)."""
    x_reg, _ = register(q, points)
    sizes = [len(FREE[n]) for n in FREE]

    def unpack(x):
        geometry, k = {}, 0
        for name, size in zip(FREE, sizes):
            geometry[name] = np.zeros(6)
            geometry[name][FREE[name]] = x[k: k + size]
            k += size
        return geometry, x[k:]

    def residual(x):
        geometry, reg = unpack(x)
        return (_predict(reg, q, geometry) - points).ravel()

    fit = least_squares(residual, np.concatenate([np.zeros(sum(sizes)), x_reg]), method="lm", xtol=1e-12, ftol=1e-12)
    return unpack(fit.x)


def rms(q, points, geometry, reg) -> float:
    """Position RMS (mm) of a fitted model on poses q (N, 6) rad and points (N, 3) mm."""
    return float(np.sqrt(np.mean(np.sum((_predict(reg, q, geometry) - points) ** 2, axis=1))))
