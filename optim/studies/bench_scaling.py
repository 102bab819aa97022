"""``calsim bench`` section ``scaling``: ``calibrate`` with LM on 1,000 ... 100,000 simulated poses.

The measurements come as a user brings them: this process simulates each campaign once (the
seed's Table-2 errors, 0.01 mm noise, seed 0) and writes it as a measurement CSV with its sidecar
into a temporary folder, with a 30-pose warm-up campaign beside it. Each size is then measured in a
fresh Python process (``python -m calsim.optim.studies.bench_scaling N REPS FOLDER``), which never
imports the simulator, so its peak resident memory (VmHWM) is what a calibration costs: the
interpreter and the imports, the dataset read from the file, and the call. The process first
calibrates the warm-up campaign, untimed, so compiled kernels and lazy imports are not charged to
the timed call (their memory is, in the peak); then it times
``calsim.optim.calibrate(robot, data, method="lm")`` on N poses and reports the wall time, the peak
RSS of the whole process and the traced peak of the call alone (tracemalloc, in a further,
untimed call). Wall time: the median of three calls up to 20,000 poses, one call above.

The baseline beside the 20,000-pose figure is the same tree with the two large-campaign paths
switched off in the child (``--direct``): the identifiability analyses on the full 3N x P
Jacobian instead of its R factor, and the Jacobian in one pass instead of in pose chunks. The
nominal Jacobian is computed once per problem in both (``Problem.nominal_jacobian``); before that
change the same call measured 7.8 s (library) and 31 s / 387 MB (``calsim calibrate``) here.
Until this section read its campaigns from files, the child simulated them itself, and MuJoCo,
the simulator and the in-memory campaign added 70-90 MB to every peak (347 MB at 20,000 poses).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIZES = (1_000, 10_000, 20_000, 100_000)
TARGET_POSES = 20_000
TARGET_S, TARGET_MB = 3.0, 300.0
WARM_UP_POSES = 30


def _peak_rss_mb() -> float:
    """This process's peak resident memory, MB: /proc's VmHWM (reset at exec; Linux's ru_maxrss keeps the
    parent's peak across fork + exec, so a child of a large process would report the parent's)."""
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _child(n: int, direct: bool, reps: int, folder: Path) -> dict:
    import tracemalloc

    from calsim.models.dataset import read_dataset
    from calsim.models.robot import load_robot
    from calsim.optim import calibrate, identifiability, problem

    if direct:
        identifiability.COMPRESS_ROWS = sys.maxsize
        problem.JACOBIAN_CHUNK = sys.maxsize
    robot = load_robot("kr10-paper")
    calibrate(robot, read_dataset(_campaign(folder, WARM_UP_POSES), robot=robot), method="lm")  # warm-up
    data = read_dataset(_campaign(folder, n), robot=robot)
    before_mb = _peak_rss_mb()
    walls = []
    for _ in range(reps):  # a fresh process's first large call also pays page faults: median of a few
        start = time.perf_counter()
        cal = calibrate(robot, data, method="lm")
        walls.append(time.perf_counter() - start)
    peak_mb = _peak_rss_mb()
    tracemalloc.start()
    calibrate(robot, data, method="lm")
    traced = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return {
        "poses": n,
        "wall_s": float(sorted(walls)[len(walls) // 2]),
        "walls_s": walls,
        "peak_rss_mb": peak_mb,
        "rss_before_call_mb": before_mb,
        "call_traced_peak_mb": traced,
        "fitness_mm": float(cal.result.fun),
        "nit": int(cal.result.nit),
    }


def _campaign(folder: Path, n: int) -> Path:
    return Path(folder) / f"poses-{n}.csv"


def _write_campaigns(folder: Path, sizes: tuple[int, ...]) -> None:
    """The measurement CSVs (with sidecars) of every size and of the warm-up, simulated once."""
    from calsim.models.dataset import write_dataset
    from calsim.models.error_sets import make_error_table
    from calsim.models.robot import load_robot
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    robot = load_robot("kr10-paper")
    errors = make_error_table("table2", robot.n_joints)
    for n in sorted({WARM_UP_POSES, *sizes}):
        write_dataset(_campaign(folder, n), simulate(robot, errors, n, noise=IsotropicNoise(0.01), seed=0))


def _run(n: int, folder: Path, direct: bool = False, reps: int = 3) -> dict:
    reps = 1 if n > TARGET_POSES else reps
    args = [sys.executable, "-m", "calsim.optim.studies.bench_scaling", str(n), str(reps), str(folder)] + (["--direct"] if direct else [])
    done = subprocess.run(args, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_scaling(repeats: int, sizes: tuple[int, ...] = SIZES) -> dict:
    """Wall time and peak memory of LM ``calibrate`` per pose count; the 20,000-pose target beside its baseline."""
    load_before = os.getloadavg()[0]
    reps = max(1, min(repeats, 3))
    with tempfile.TemporaryDirectory(prefix="calsim-scaling-") as folder:
        _write_campaigns(Path(folder), sizes)
        rows = [_run(n, Path(folder), reps=reps) for n in sizes]
        base = _run(TARGET_POSES, Path(folder), direct=True, reps=reps) if TARGET_POSES in sizes else None
    out: dict = {
        "case": "calibrate(method='lm'), kr10-paper, Table-2 errors, 0.01 mm noise, read from a CSV; one fresh process per size",
        "sizes": rows,
    }
    small, large = rows[0], rows[-1]
    ratio_n = large["poses"] / small["poses"]
    out["time_ratio_largest_vs_smallest"] = large["wall_s"] / small["wall_s"]
    out["pose_ratio_largest_vs_smallest"] = ratio_n
    target = next((r for r in rows if r["poses"] == TARGET_POSES), None)
    if target is not None and base is not None:
        out["target_20000"] = {
            "wall_s": target["wall_s"],
            "peak_rss_mb": target["peak_rss_mb"],
            "target_s": TARGET_S,
            "target_mb": TARGET_MB,
            "baseline_direct_path_wall_s": base["wall_s"],
            "baseline_direct_path_peak_rss_mb": base["peak_rss_mb"],
            "baseline_before_change_library_s": 7.8,  # issue 22, measured before Problem.nominal_jacobian
            "speedup_vs_direct_path": base["wall_s"] / target["wall_s"],
            "same_fitness_as_direct_path": abs(base["fitness_mm"] - target["fitness_mm"]) <= 1e-9 * target["fitness_mm"],
        }
    out["load_average_1min_at_start_end"] = [load_before, os.getloadavg()[0]]
    return out


if __name__ == "__main__":
    print(json.dumps(_child(int(sys.argv[1]), "--direct" in sys.argv[4:], int(sys.argv[2]), Path(sys.argv[3]))))
