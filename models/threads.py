"""Threads: how many cores the compiled kernels and the BLAS behind numpy / scipy may use.

Compiled kernels (models/kinematics.py): large batches of (parameter vector, pose) pairs run
over ``kernel_threads()`` threads (numba ``prange`` over the parameter vectors), small ones and
every call when the setting is 1 on the serial kernels. The setting: ``set_kernel_threads(n)``,
or ``limited_kernel_threads(n)`` for a block, else the environment's CALSIM_THREADS, else
numba's NUMBA_NUM_THREADS (the cores). Study runs set it to 1 (optim/studies/runner.py): a study
already runs one worker per core, and a second thread per worker would only oversubscribe them.
And the kernels take a second core only when one is free (``spare_cores``, from the 1-minute load
average, read at most once a second): a parallel region waits for all its threads, and on a
machine whose cores other processes hold, each call then waits for a time slice. Measured here
at load average 14 on 2 cores: the 200 x 20 fitness batch took 0.37 ms on one thread and a median
36-48 ms on two (0.15-0.24 ms in its fastest tenth of calls, when both threads got a core).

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
import os
import sys
from functools import lru_cache

from calsim.files.exceptions import InputError

THREADS_ENV = "CALSIM_THREADS"
NUMBA_ENV = "NUMBA_NUM_THREADS"  # numba reads it when first imported, and refuses 0 or less with a traceback
MAX_THREADS = 1024  # the --workers cap (cli/options.py): more threads than that only wait for cores


def check_thread_environment(environ=None) -> None:
    """InputError unless CALSIM_THREADS and NUMBA_NUM_THREADS, where set, are whole numbers from 1 to
    MAX_THREADS. Run before numba is imported (the command line does, cli/main.py): numba fails on
    import for 0 and takes an unparsable value with a warning on stderr."""
    environ = os.environ if environ is None else environ
    for name in (THREADS_ENV, NUMBA_ENV):
        text = environ.get(name)
        if text is None or text.strip() == "":
            continue
        value = text.strip()
        if not (value.isascii() and value.isdigit() and 1 <= int(value) <= MAX_THREADS):
            raise InputError(
                f"{name}={text[:40]!r} in the environment: it must be a whole number of threads from 1 to {MAX_THREADS}; "
                "unset it to use every core"
            )
_kernel_threads: list[int | None] = [None]  # None: not set, read the environment / numba on first use


def kernel_threads() -> int:
    """Threads the compiled kernels may use (>= 1)."""
    if _kernel_threads[0] is None:
        text = os.environ.get(THREADS_ENV, "").strip()
        if text.isdigit() and int(text) >= 1:
            _kernel_threads[0] = int(text)
        else:
            import numba

            _kernel_threads[0] = int(numba.config.NUMBA_NUM_THREADS)
    return _kernel_threads[0]


def set_kernel_threads(n: int | None) -> None:
    """Set the compiled kernels' thread count (None: back to the environment's / numba's default)."""
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"kernel threads must be a positive integer, got {n!r}")
    _kernel_threads[0] = n


_load = {"at": -1.0, "spare": 0.0}


def spare_cores() -> float:
    """Cores not in use by runnable processes, from the 1-minute load average (cached for 1 s)."""
    import time

    now = time.monotonic()
    if now - _load["at"] > 1.0:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        _load.update(at=now, spare=cores - os.getloadavg()[0])
    return _load["spare"]


_force = [False]


@contextlib.contextmanager
def forced_parallel():
    """Inside the block the kernels use their threads whatever the load (``calsim bench``'s two-thread figure)."""
    before = _force[0]
    _force[0] = True
    try:
        yield
    finally:
        _force[0] = before


def use_parallel() -> bool:
    """More than one kernel thread allowed, and a core to run it on (or ``forced_parallel``)."""
    if kernel_threads() < 2:
        return False
    return _force[0] or spare_cores() >= 0.5  # our own serial call counts 1 in the load: a second core is mostly idle


@contextlib.contextmanager
def limited_kernel_threads(n: int):
    """The compiled kernels use at most ``n`` threads inside the block; the setting is restored after."""
    before = _kernel_threads[0]
    set_kernel_threads(max(1, min(n, kernel_threads())))
    try:
        yield
    finally:
        _kernel_threads[0] = before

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
