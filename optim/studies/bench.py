"""``calsim bench`` section ``study``: parallel efficiency of the study runner, 2 workers vs 1.

The study: 2 noise levels x 2 pose counts x 2 methods (lm, pso-aco in the paper's 200 x 200
configuration) x 5 repeats = 40 runs, the seed's Table-2 errors, 200 held-out poses per run.
Each configuration runs the whole study into a fresh folder through the same code path as
``calsim study`` (pool start-up, results file with fsync per row, no summary), so the wall time
is what a user waits, less the fork server's one-time start (reported apart). Work = the sum of the runs' own wall times; efficiency = work / (workers x
wall), the share of the workers' time spent in runs rather than start-up, IPC and idling.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .definition import Study
from .study import run_study
from .execution import PoolExecutor, default_workers
from .results import read_results
from .spec import build_study

BENCH_GRID = {"noise": [0.01, 0.02], "poses": [20, 50], "methods": ["lm", "pso-aco"]}
BENCH_REPEATS = 5  # 2 x 2 x 2 x 5 = 40 runs


def _one(study: Study, workers: int) -> tuple[float, float, dict]:
    with tempfile.TemporaryDirectory(prefix="calsim-bench-study-") as tmp:
        folder = Path(tmp) / "study"
        start = time.perf_counter()
        run_study(study, folder, PoolExecutor(workers))
        wall = time.perf_counter() - start
        rows = read_results(folder)
        work = float(sum(r.wall_s for r in rows))
        by_id = {r.run_id: r.timeless() for r in rows}
    return wall, work, by_id


def bench_study(repeats: int) -> dict:
    """Wall time of a 40-run study on 1 and on 2 local workers (median of up to 3 each)."""
    load_before = os.getloadavg()[0]
    study = build_study(BENCH_GRID, {"repeats": BENCH_REPEATS})
    times = max(1, min(repeats, 3))
    out: dict = {"study": "2 noise (0.01, 0.02 mm) x 2 pose counts (20, 50) x 2 methods (lm, pso-aco) x 5 repeats = 40 runs", "timings": times}
    # The fork server starts once per calsim process (imports, compiled kernels); start it
    # untimed so that neither configuration is charged for it, and report it on its own.
    start = time.perf_counter()
    _one(build_study({"poses": [10]}, {"repeats": 1}), 2)
    out["first_study_start_up_s"] = time.perf_counter() - start
    rows = {}
    walls: dict[int, list[float]] = {}
    works: dict[int, list[float]] = {}
    for _ in range(times):
        for workers in (1, 2):  # interleaved, so a slow spell of the machine hits both
            wall, work, rows[workers] = _one(study, workers)
            walls.setdefault(workers, []).append(wall)
            works.setdefault(workers, []).append(work)
    for workers in (1, 2):
        wall, work = float(np.median(walls[workers])), float(np.median(works[workers]))
        out[f"workers_{workers}"] = {"wall_s": wall, "work_s": work, "efficiency": work / (workers * wall), "walls_s": walls[workers]}
    out["speedup_2_vs_1"] = out["workers_1"]["wall_s"] / out["workers_2"]["wall_s"]
    out["same_results_on_1_and_2_workers"] = rows[1] == rows[2]
    out["cpus"] = default_workers()
    # other processes on the machine take cores from the 2-worker case first: say how busy it was
    out["load_average_1min_at_start_end"] = [load_before, os.getloadavg()[0]]
    return out
