"""Where study runs execute: a local process pool (default) or a Dask distributed cluster.

Both executors take the pending runs and call ``on_row(row)`` in the parent process as each run
finishes, in completion order; the parent alone writes the results file. Runs are pure, so the
rows do not depend on the executor, the worker count or the order.

Local pool: ``forkserver`` workers (a fork of a clean server that has already imported calsim:
fast to start, and safe although the parent runs a progress-bar thread). Workers ignore SIGINT —
Ctrl-C stops the parent, which lets the runs in flight finish, writes them, and cancels the rest —
and exit on their own if the parent dies (kill -9), instead of idling as orphans.

Dask: ``--dask ADDRESS`` connects to the user's scheduler; ``--dask local`` starts a LocalCluster
whose scheduler, workers and status HTTP server listen on 127.0.0.1 only (free ports, no
dashboard). Connection, worker presence and that the workers can import calsim are all checked
before any run starts.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterable

from calsim.files.exceptions import InputError
from calsim.optim.report import calsim_version

from calsim.optim.studies.records import RunRow
from calsim.optim.studies.runner import run_one
from calsim.optim.studies.spec import Run

FAULT_ENV = "CALSIM_STUDY_FAULT"  # test hook, see study_cmd and the durability tests


class StudyError(RuntimeError):
    """The study stopped for a reason that is not the user's input (a worker died)."""


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _watch_parent(lifeline) -> None:
    # The parent alone holds the write end: EOF means it is gone, even while it is an unreaped
    # zombie (which a pid check would still see as alive).
    try:
        lifeline.recv()
    except (EOFError, OSError):
        pass
    os._exit(1)


def _init_worker(lifeline) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(lifeline,), daemon=True).start()


def _pool_task(run: Run) -> RunRow:
    fault = os.environ.get(FAULT_ENV, "")
    if fault == f"crash-worker:{run.run_id}":
        os._exit(3)  # a worker dying mid-run, as after a segfault or the OOM killer
    return run_one(run)


class PoolExecutor:
    """Runs on a local process pool of ``workers`` processes."""

    def __init__(self, workers: int):
        if workers < 1:
            raise InputError(f"--workers must be at least 1, got {workers}")
        self.workers = workers

    warning = None

    def describe(self) -> str:
        return f"local process pool, {self.workers} worker{'s' if self.workers > 1 else ''}"

    def run(self, runs: Iterable[Run], on_row: Callable[[RunRow], None]) -> None:
        ctx = multiprocessing.get_context("forkserver")
        # Workers re-import the parent's main module; preload what it and the tasks import, so
        # a worker starts in milliseconds instead of re-importing the CLI (~0.4 s each)
        ctx.set_forkserver_preload(["__main__", "calsim.cli.main", "calsim.cli.study_cmd", "calsim.optim.studies.worker", "calsim.optim.studies.runner", __name__])
        lifeline, keep_alive = ctx.Pipe(duplex=False)
        pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker, initargs=(lifeline,))
        try:
            self._run(pool, runs, on_row)
        finally:
            keep_alive.close()
            lifeline.close()

    def _run(self, pool: ProcessPoolExecutor, runs: Iterable[Run], on_row: Callable[[RunRow], None]) -> None:
        futures = [pool.submit(_pool_task, run) for run in runs]
        written = set()
        try:
            for future in as_completed(futures):
                written.add(future)  # before on_row: interrupted mid-write, a row is lost (and redone), never doubled
                on_row(future.result())
        except BrokenProcessPool:
            pool.shutdown(wait=False, cancel_futures=True)
            raise StudyError("a worker process died (killed, out of memory or crashed)") from None
        except KeyboardInterrupt:
            # let the runs in flight finish and keep them; drop the queued ones
            for future in futures:
                future.cancel()
            pool.shutdown(wait=True)
            for future in futures:
                if future not in written and future.done() and not future.cancelled() and future.exception() is None:
                    on_row(future.result())
            raise
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)

    def close(self) -> None:
        pass


def _probe() -> str:
    """Runs on every Dask worker before the study: proves calsim imports there; its version."""
    return calsim_version()


class DaskExecutor:
    """Runs on a Dask distributed cluster: the user's (an address) or a LocalCluster ('local')."""

    def __init__(self, address: str, *, workers: int, timeout_s: float):
        try:
            import distributed
        except ImportError:
            raise InputError("--dask needs dask[distributed]: pip install 'dask[distributed]'") from None
        if workers < 1:
            raise InputError(f"--workers must be at least 1, got {workers}")
        self.address = address
        self.cluster = None
        try:
            if address == "local":
                self.cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, silence_logs=logging.ERROR,
                    # the scheduler's HTTP status server: localhost too, and on a free port
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                )
                self.client = distributed.Client(self.cluster, timeout=f"{timeout_s}s")
            else:
                self.client = distributed.Client(address, timeout=f"{timeout_s}s")
        except (OSError, ValueError, TimeoutError) as exc:
            self.close()
            raise InputError(f"no Dask scheduler answers at {address} ({' '.join(str(exc).split())})") from None
        try:
            self.client.wait_for_workers(1, timeout=timeout_s)
        except (TimeoutError, OSError):
            self.close()
            raise InputError(f"the Dask cluster at {address} has no workers") from None
        try:
            self.versions = self.client.run(_probe)
        except Exception as exc:  # noqa: BLE001 - any failure here means the workers cannot run calsim
            self.close()
            raise InputError(f"the Dask workers at {address} cannot run calsim ({type(exc).__name__}: {' '.join(str(exc).split())})") from None
        self.n_workers = len(self.versions)
        others = sorted({v for v in self.versions.values() if v != calsim_version()})
        # a different calsim on the workers may compute different numbers: say so, but let the user decide
        self.warning = f"the Dask workers run calsim {', '.join(others)}, this is {calsim_version()}" if others else None

    def describe(self) -> str:
        where = "LocalCluster on 127.0.0.1" if self.cluster is not None else f"Dask cluster {self.address}"
        return f"{where}, {self.n_workers} worker{'s' if self.n_workers > 1 else ''}"

    def run(self, runs: Iterable[Run], on_row: Callable[[RunRow], None]) -> None:
        import distributed

        runs = list(runs)
        if not runs:
            return
        futures = self.client.map(run_one, runs, key=[f"calsim-run-{r.run_id}" for r in runs])
        try:
            for future in distributed.as_completed(futures):
                try:
                    on_row(future.result())
                except CancelledError:
                    continue
        except distributed.KilledWorker as exc:
            raise StudyError(f"Dask gave up on a run after its workers died ({exc})") from None
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        if self.cluster is not None:
            self.cluster.close()
