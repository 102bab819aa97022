"""Threads: how many cores the BLAS behind numpy / scipy may use for a call.

Small dense linear algebra (the SVD and QR of a 60 x 48 identification Jacobian) runs in well
under a millisecond on one thread, but OpenBLAS's threaded path on a shared two-core machine
waits for a second core that other processes hold: measured here 45-96 ms for one 60 x 48 SVD
with 2 BLAS threads against 0.26 ms with one (docs/budgets.md, "Threads"). ``single_blas_thread``
runs a block with one BLAS thread (threadpoolctl, the maintained way to do it at run time; the
setting is restored on exit). Results do not depend on it: OpenBLAS splits a product by output
blocks, never along the sum, so every entry is summed in the same order.
"""

from __future__ import annotations

import contextlib
import sys
from functools import lru_cache

SMALL_ROWS = 3000  # Jacobians up to this many rows (1,000 poses) are "small": one BLAS thread


@lru_cache(maxsize=2)
def _controller(with_scipy: bool):
    """The loaded BLAS libraries (numpy's, and scipy's own once scipy.linalg is imported); a scan costs ~5 ms."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def single_blas_thread(active: bool = True):
    """Context manager: the BLAS libraries loaded so far use one thread inside it (when ``active``)."""
    if not active:
        return contextlib.nullcontext()
    return _controller("scipy.linalg" in sys.modules).limit(limits=1, user_api="blas")
