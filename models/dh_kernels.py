"""The compiled standard-DH kernels of models/kinematics.py: target positions and the eq.-(1) sums.

Layout (structure of arrays): for one parameter vector p the walk from the tool back to the base
runs link by link over a block of poses, the pose loop innermost, so LLVM vectorises it (four
poses per AVX2 instruction). Each pose sees the same operations in the same order as the
pair-at-a-time kernel before it (models/kinematics_pairs.py): no fastmath, no reassociation, the
sum over poses one sequential loop in pose order. So every output is bit-identical to that
kernel's (tests/test_parallel_kernels.py).

Link constants ``links`` (P, 6, J): a, cos alpha, sin alpha, cos theta0, sin theta0, d of each
parameter vector (nominal table + errors). ``fill=True``: the kernel computes them itself, per
vector, inside the parallel loop; that needs its cos / sin to give numpy's bits, which
``trig_in_kernel()`` checks once per process on the compiled kernels themselves (numpy's float64
cos / sin may be SIMD approximations on some CPUs, not the C library's; LLVM also fuses each
cos / sin pair into one sincos call, which the probe covers as well). Otherwise the caller
fills them with numpy (``link_terms``), as before. Poses: ``cq``, ``sq`` (J, N) cos / sin of the
signed joint variables, ``shift`` (3, N) per-row target shifts (``PoseSet.columns``); ``tool``
(1 or P, 3) mm; ``measured`` (3, N) mm in DH frame 0.

Parallel variants split the parameter vectors into ``threads`` contiguous chunks (numba prange
over the chunks: one scratch block per thread); each vector is still one thread's loop.
"""

from __future__ import annotations

import numba
import numpy as np

POSE_BLOCK = 64  # poses walked together: the block's x, y, z stay in L1


def link_terms(dh: np.ndarray, errors: np.ndarray) -> np.ndarray:
    """(P, 6, J) link constants from the (J, 4) nominal table and a (P, 4J) error batch, with numpy's trig."""
    full = dh[None, :, :] + errors.reshape(errors.shape[0], dh.shape[0], 4)
    terms = np.ascontiguousarray(full.transpose(0, 2, 1))  # (P, 4, J): a, alpha, theta, d
    links = np.empty((errors.shape[0], 6, dh.shape[0]))
    links[:, 0], links[:, 5] = terms[:, 0], terms[:, 3]
    angles = terms[:, 1:3]
    links[:, 1:5:2], links[:, 2:5:2] = np.cos(angles), np.sin(angles)  # (ca, ct), (sa, st)
    return links


@numba.njit(cache=True)
def _fill(p, dh, errors, links):
    for i in range(dh.shape[0]):
        alpha = dh[i, 1] + errors[p, 4 * i + 1]
        theta = dh[i, 2] + errors[p, 4 * i + 2]
        links[p, 0, i] = dh[i, 0] + errors[p, 4 * i]
        links[p, 1, i] = np.cos(alpha)
        links[p, 2, i] = np.sin(alpha)
        links[p, 3, i] = np.cos(theta)
        links[p, 4, i] = np.sin(theta)
        links[p, 5, i] = dh[i, 3] + errors[p, 4 * i + 3]


@numba.njit(cache=True)
def _walk_block(p, k0, m, links, cq, sq, shift, tool, vx, vy, vz):
    """vx, vy, vz[:m] = the target of parameter vector p at poses k0 .. k0+m-1, DH frame 0, mm."""
    t = p if tool.shape[0] > 1 else 0
    tx, ty, tz = tool[t, 0], tool[t, 1], tool[t, 2]
    for k in range(m):
        vx[k] = tx + shift[0, k0 + k]
        vy[k] = ty + shift[1, k0 + k]
        vz[k] = tz + shift[2, k0 + k]
    for i in range(links.shape[2] - 1, -1, -1):
        ai, cai, sai, cti, sti, di = links[p, 0, i], links[p, 1, i], links[p, 2, i], links[p, 3, i], links[p, 4, i], links[p, 5, i]
        cqi, sqi = cq[i, k0:k0 + m], sq[i, k0:k0 + m]
        for k in range(m):
            c = cti * cqi[k] - sti * sqi[k]
            s = sti * cqi[k] + cti * sqi[k]
            ux = vx[k] + ai
            uy = cai * vy[k] - sai * vz[k]
            uz = sai * vy[k] + cai * vz[k] + di
            vx[k] = c * ux - s * uy
            vy[k] = s * ux + c * uy
            vz[k] = uz


@numba.njit(cache=True)
def _position_rows(p0, p1, dh, errors, links, fill, cq, sq, shift, tool, out):
    """out[p0:p1] (., N, 3): the targets of parameter vectors p0 .. p1-1."""
    n = cq.shape[1]
    vx, vy, vz = np.empty(POSE_BLOCK), np.empty(POSE_BLOCK), np.empty(POSE_BLOCK)
    for p in range(p0, p1):
        if fill:
            _fill(p, dh, errors, links)
        for k0 in range(0, n, POSE_BLOCK):
            m = min(POSE_BLOCK, n - k0)
            _walk_block(p, k0, m, links, cq, sq, shift, tool, vx, vy, vz)
            for k in range(m):
                out[p, k0 + k, 0] = vx[k]
                out[p, k0 + k, 1] = vy[k]
                out[p, k0 + k, 2] = vz[k]


@numba.njit(cache=True)
def _distance_rows(p0, p1, dh, errors, links, fill, cq, sq, shift, tool, measured, squared, out):
    """out[p0:p1]: the sum over poses of |target - measured| (or of its square)."""
    n = cq.shape[1]
    vx, vy, vz = np.empty(POSE_BLOCK), np.empty(POSE_BLOCK), np.empty(POSE_BLOCK)
    for p in range(p0, p1):
        if fill:
            _fill(p, dh, errors, links)
        total = 0.0
        for k0 in range(0, n, POSE_BLOCK):
            m = min(POSE_BLOCK, n - k0)
            _walk_block(p, k0, m, links, cq, sq, shift, tool, vx, vy, vz)
            for k in range(m):  # vectorised: the per-pose terms, into vx
                e2 = (vx[k] - measured[0, k0 + k]) ** 2 + (vy[k] - measured[1, k0 + k]) ** 2 + (vz[k] - measured[2, k0 + k]) ** 2
                vx[k] = e2 if squared else np.sqrt(e2)
            for k in range(m):  # sequential, in pose order
                total += vx[k]
        out[p] = total


@numba.njit(cache=True)
def positions_kernel(dh, errors, links, fill, cq, sq, shift, tool, out):
    _position_rows(0, errors.shape[0], dh, errors, links, fill, cq, sq, shift, tool, out)


@numba.njit(cache=True)
def distance_kernel(dh, errors, links, fill, cq, sq, shift, tool, measured, squared, out):
    _distance_rows(0, errors.shape[0], dh, errors, links, fill, cq, sq, shift, tool, measured, squared, out)


@numba.njit(cache=True, parallel=True)
def positions_kernel_parallel(dh, errors, links, fill, cq, sq, shift, tool, out, threads):
    p = errors.shape[0]
    chunks = min(p, threads)
    for c in numba.prange(chunks):
        _position_rows(c * p // chunks, (c + 1) * p // chunks, dh, errors, links, fill, cq, sq, shift, tool, out)


@numba.njit(cache=True, parallel=True)
def distance_kernel_parallel(dh, errors, links, fill, cq, sq, shift, tool, measured, squared, out, threads):
    p = errors.shape[0]
    chunks = min(p, threads)
    for c in numba.prange(chunks):
        _distance_rows(c * p // chunks, (c + 1) * p // chunks, dh, errors, links, fill, cq, sq, shift, tool, measured, squared, out)


_trig_ok: dict[bool, bool] = {}  # parallel kernel? -> its cos / sin give numpy's bits


def trig_in_kernel(parallel: bool = False) -> bool:
    """The serial (or parallel) kernels' own cos / sin give numpy's bits (checked once per process each).

    The probe: 4,096 link angles over [-2 pi, 2 pi] (the DH tables' range and beyond) through the
    compiled distance and positions kernels with ``fill=True``; the link constants each wrote must
    equal ``link_terms``'s.
    Two different implementations of cos / sin differ on a good share of such inputs. The parallel
    kernel is probed only when it is about to run (study workers, on one thread, never load it)."""
    if parallel not in _trig_ok:
        rng = np.random.default_rng(20260101)
        j = 8
        dh = np.column_stack([rng.uniform(-500, 500, j), rng.uniform(-np.pi, np.pi, j), rng.uniform(-np.pi, np.pi, j), rng.uniform(-500, 500, j)])
        errors = rng.uniform(-np.pi, np.pi, (256, 4 * j))
        want = link_terms(dh, errors)
        poses = (np.ones((j, 1)), np.zeros((j, 1)), np.zeros((3, 1)), np.zeros((1, 3)))  # cq, sq, shift, tool: one pose
        distance_links, position_links = np.empty_like(want), np.empty_like(want)  # each kernel is compiled on its own: probe both
        distance_args = (dh, errors, distance_links, True, *poses, np.zeros((3, 1)), False, np.empty(len(errors)))
        position_args = (dh, errors, position_links, True, *poses, np.empty((len(errors), 1, 3)))
        if parallel:
            distance_kernel_parallel(*distance_args, 2)
            positions_kernel_parallel(*position_args, 2)
        else:
            distance_kernel(*distance_args)
            positions_kernel(*position_args)
        _trig_ok[parallel] = bool(np.array_equal(distance_links, want) and np.array_equal(position_links, want))
    return _trig_ok[parallel]
