"""``calsim bench`` sections ``recording`` and ``startup``: whole ``calsim`` commands.

``recording``: ``calsim run`` (defaults: pso-aco, 20 + 200 poses) with and without its recording,
interleaved, in this process (through the ``run_command`` hook the command line gives: the
library does not import the command line) and as fresh processes. ``startup``: whole processes
as a user starts them.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

STARTUP_COMMANDS = {"help": ["--help"], "methods": ["methods"], "run --no-record": ["run", "--no-record", "--quiet"]}


def _calsim_process(args: Sequence[str], cwd: str | None = None) -> None:
    subprocess.run([sys.executable, "-m", "calsim.cli.main", *args], check=True, capture_output=True, cwd=cwd)


def _run_args(folder: Path, record: bool) -> list[str]:
    return ["run", "--out", str(folder), "--quiet"] + ([] if record else ["--no-record"])


def bench_recording(repeats: int, run_command: Callable[[Sequence[str]], None]) -> dict:
    """Median wall times of ``calsim run`` with / without ``run.rrd``; ``run_command(args)`` runs a
    ``calsim`` command in this process. The first in-process round warms caches (numba, imports)."""
    runs = max(3, min(repeats, 9))
    times: dict[bool, list[float]] = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs + 1):
            for record in (False, True):
                start = time.perf_counter()
                run_command(_run_args(Path(tmp) / f"{k}-{record}", record))
                if k:
                    times[record].append(time.perf_counter() - start)
        size = (Path(tmp) / f"{runs}-True" / "run.rrd").stat().st_size
        # the command as a user runs it: a fresh process each time
        cli: dict[bool, list[float]] = {True: [], False: []}
        for k in range(runs):
            for record in (False, True):
                start = time.perf_counter()
                _calsim_process(_run_args(Path(tmp) / f"cli{k}-{record}", record))
                cli[record].append(time.perf_counter() - start)
    with_rec, without = float(np.median(times[True])), float(np.median(times[False]))
    cli_with, cli_without = float(np.median(cli[True])), float(np.median(cli[False]))
    return {
        "runs": runs,
        "in_process_with_recording_median_s": with_rec,
        "in_process_without_recording_median_s": without,
        "in_process_overhead": with_rec / without - 1.0,
        "command_with_recording_median_s": cli_with,
        "command_without_recording_median_s": cli_without,
        "command_overhead": cli_with / cli_without - 1.0,
        "rrd_bytes": size,
    }


def bench_startup(repeats: int) -> dict:
    """Whole ``calsim`` processes, as a user starts them: medians of >= 5 runs, commands interleaved.

    One untimed round first fills the numba on-disk cache and the OS file cache.
    """
    runs = max(5, min(repeats, 9))
    times: dict[str, list[float]] = {name: [] for name in STARTUP_COMMANDS}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs + 1):
            for name, args in STARTUP_COMMANDS.items():
                if args[0] == "run":
                    args = [*args, "--out", str(Path(tmp) / f"run{k}")]
                start = time.perf_counter()
                _calsim_process(args, cwd=tmp)
                if k:
                    times[name].append(time.perf_counter() - start)
    return {"runs": runs, "median_s": {name: float(np.median(t)) for name, t in times.items()}, "min_s": {name: float(np.min(t)) for name, t in times.items()}}
