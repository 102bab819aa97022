"""The compiled kernels as they were before issue 22: one (parameter vector, pose) pair at a time.

The reference the pose-vectorised kernels of models/kinematics.py are checked against bit for
bit (tests/test_parallel_kernels.py), and the baseline ``calsim bench`` (section
``kinematics``) times beside them. Same arguments as the old kernels: link terms (P, J) each,
``cq`` / ``sq`` (N, J) cos / sin of the signed joint variables, ``tool`` (P, 3), ``shift`` (N, 3),
``measured`` (N, 3), ``out`` (P,) or (P, N, 3).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _target(p, n, a, ca, sa, ct, st, d, cq, sq, tool, shift):
    vx, vy, vz = tool[p, 0] + shift[n, 0], tool[p, 1] + shift[n, 1], tool[p, 2] + shift[n, 2]
    for i in range(a.shape[1] - 1, -1, -1):
        c = ct[p, i] * cq[n, i] - st[p, i] * sq[n, i]
        s = st[p, i] * cq[n, i] + ct[p, i] * sq[n, i]
        ux = vx + a[p, i]
        uy = ca[p, i] * vy - sa[p, i] * vz
        uz = sa[p, i] * vy + ca[p, i] * vz + d[p, i]
        vx = c * ux - s * uy
        vy = s * ux + c * uy
        vz = uz
    return vx, vy, vz


@numba.njit(cache=True)
def positions_kernel(a, ca, sa, ct, st, d, cq, sq, tool, shift, out):
    for p in range(a.shape[0]):
        for n in range(cq.shape[0]):
            x, y, z = _target(p, n, a, ca, sa, ct, st, d, cq, sq, tool, shift)
            out[p, n, 0] = x
            out[p, n, 1] = y
            out[p, n, 2] = z


@numba.njit(cache=True)
def distance_kernel(a, ca, sa, ct, st, d, cq, sq, tool, shift, measured, squared, out):
    for p in range(a.shape[0]):
        total = 0.0
        for n in range(cq.shape[0]):
            x, y, z = _target(p, n, a, ca, sa, ct, st, d, cq, sq, tool, shift)
            e2 = (x - measured[n, 0]) ** 2 + (y - measured[n, 1]) ** 2 + (z - measured[n, 2]) ** 2
            total += e2 if squared else np.sqrt(e2)
        out[p] = total


def link_terms(dh: np.ndarray, errors: np.ndarray):
    """The old wrapper's link constants from a (J, 4) table and a (P, 4J) batch: a, ca, sa, ct, st, d."""
    full = dh[None, :, :] + errors.reshape(errors.shape[0], dh.shape[0], 4)
    a, alpha, theta, d = np.ascontiguousarray(full.transpose(2, 0, 1))
    return a, np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta), d
