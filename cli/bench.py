"""``calsim bench``: throughput and wall-time figures, written to a JSON file."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from calsim.files import outputs
from calsim.models.robot import Robot, load_robot

from .app import app
from .defaults import QUIET_HELP


def median_seconds(fn, repeats: int) -> float:
    fn()  # warm-up (JIT, caches)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def matrix_positions(robot: Robot, errors: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The straightforward baseline: broadcast 4x4 DH matrices over (P, N) and multiply them out."""
    p, n = errors.shape[0], q.shape[0]
    dh = robot.dh[None] + errors.reshape(p, robot.n_joints, 4)
    total = np.broadcast_to(np.eye(4), (p, n, 4, 4))
    for i in range(robot.n_joints):
        theta = dh[:, i, 2][:, None] + robot.signs[i] * q[None, :, i]
        a, alpha, d = dh[:, i, 0][:, None], dh[:, i, 1][:, None], dh[:, i, 3][:, None]
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.broadcast_to(np.cos(alpha), (p, n)), np.broadcast_to(np.sin(alpha), (p, n))
        t = np.zeros((p, n, 4, 4))
        t[..., 0, 0], t[..., 0, 1], t[..., 0, 2], t[..., 0, 3] = ct, -st * ca, st * sa, a * ct
        t[..., 1, 0], t[..., 1, 1], t[..., 1, 2], t[..., 1, 3] = st, ct * ca, -ct * sa, a * st
        t[..., 2, 1], t[..., 2, 2], t[..., 2, 3] = sa, ca, np.broadcast_to(d, (p, n))
        t[..., 3, 3] = 1.0
        total = total @ t
    return total[..., :3, :3] @ robot.tool + total[..., :3, 3]


def bench_kinematics(repeats: int, particles: int = 200, poses: int = 20) -> dict:
    from calsim.models import kinematics  # numba

    robot = load_robot("kr10-paper")
    rng = np.random.default_rng(0)
    errors = rng.uniform(-0.05, 0.05, (particles, robot.n_params))
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (poses, robot.n_joints))
    prepared = kinematics.prepare_poses(robot, q)
    measured = kinematics.positions(robot, np.zeros(robot.n_params), prepared)
    import os

    from calsim.models import threads

    evals = particles * poses
    load_before = os.getloadavg()[0]
    # one thread vs the parallel kernels (forced: the figure of both cores, whatever the load), interleaved call by call
    times = {"positions_1": [], "positions_2": [], "fit_1": [], "fit_2": [], "fit_auto": []}
    calls = {
        "positions": lambda: kinematics.positions(robot, errors, prepared),
        "fit": lambda: kinematics.distance_sum(robot, errors, prepared, measured),
    }
    for fn in calls.values():
        fn()
        with threads.forced_parallel():
            fn()  # compile / warm both variants
    for _ in range(repeats):
        for name, fn in calls.items():
            with threads.limited_kernel_threads(1):
                start = time.perf_counter()
                fn()
                times[f"{name}_1"].append(time.perf_counter() - start)
            with threads.forced_parallel():
                start = time.perf_counter()
                fn()
                times[f"{name}_2"].append(time.perf_counter() - start)
        start = time.perf_counter()
        calls["fit"]()  # what a swarm gets: parallel only when a core is free
        times["fit_auto"].append(time.perf_counter() - start)
    med = {k: float(np.median(v)) for k, v in times.items()}
    fastest_tenth = {k: float(np.percentile(v, 10)) for k, v in times.items()}
    t_mat = median_seconds(lambda: matrix_positions(robot, errors, q), max(5, repeats // 10))
    return {
        "batch": {"particles": particles, "poses": poses},
        "positions_evals_per_s": evals / med["positions_2"],
        "positions_one_thread_evals_per_s": evals / med["positions_1"],
        "eq1_fitness_evals_per_s": evals / med["fit_2"],
        "eq1_fitness_one_thread_evals_per_s": evals / med["fit_1"],
        "eq1_fitness_auto_evals_per_s": evals / med["fit_auto"],
        "eq1_fitness_two_threads_vs_one": med["fit_1"] / med["fit_2"],
        "eq1_fitness_two_threads_vs_one_fastest_tenth": fastest_tenth["fit_1"] / fastest_tenth["fit_2"],
        "target_two_threads_vs_one": 2.0,
        "threads": threads.kernel_threads(),
        "matrix_baseline_evals_per_s": evals / t_mat,
        "speedup_vs_matrix_baseline": t_mat / med["positions_1"],
        "median_s": {**med, "matrix_baseline": t_mat},
        "load_average_1min_at_start_end": [load_before, os.getloadavg()[0]],
    }


def _seed_problem():
    from calsim.optim.problem import Problem
    from calsim.sim.noise import IsotropicNoise
    from calsim.sim.campaign import simulate
    from calsim.models.error_sets import make_error_table

    robot = load_robot("kr10-paper")
    data = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=0)
    return robot, data, Problem.from_dataset(robot, data)


def bench_identifiers(repeats: int) -> dict:
    """pso-aco in the paper's configuration vs pyswarms GlobalBestPSO on a 4x4-matrix fitness; LM; CMA-ES.

    pso-aco and pyswarms alternate run by run, so a busy spell of the machine hits both and their
    ratio holds even when the absolute times do not.
    """
    import os

    from calsim.optim.budget import DEFAULT_BUDGET
    from calsim.optim.registry import solve

    load_before = os.getloadavg()[0]
    robot, data, problem = _seed_problem()
    runs = max(3, min(repeats, 15))
    seeds = iter(range(10**6))

    def pso_aco():  # the paper's reading: 200 particles x 200 iterations, 48,400 evaluations
        return solve("pso-aco", problem, rng=np.random.default_rng(next(seeds)), budget=None)

    t_aco_budget = median_seconds(lambda: solve("pso-aco", problem, rng=np.random.default_rng(next(seeds))), runs)
    t_lm = median_seconds(lambda: solve("lm", problem, rng=np.random.default_rng(0)), max(runs, 20))
    cma = bench_cmaes(problem, min(runs, 6))
    t_cma = cma["cmaes_median_s"]
    out = {
        "case": "seed Table-2, 20 poses, noise-free; pso-aco 200 particles x 200 iterations (48,400 evaluations)",
        "pso_aco_median_s": None,
        "pso_aco_budget_40000_median_s": t_aco_budget,
        "cmaes_budget_40000_median_s": t_cma,
        "cmaes_vs_before": cma,
        "lm_median_s": t_lm,
        "budget": DEFAULT_BUDGET,
        "runs": runs,
    }
    try:
        import pyswarms
    except ImportError:
        out["pyswarms"] = "not installed (pip install '.[bench]')"
        out["pso_aco_median_s"] = median_seconds(pso_aco, runs)
        return out
    q = data.q
    measured = data.points_mm
    lower, upper = problem.lower, problem.upper

    def matrix_fitness(x):
        return np.linalg.norm(matrix_positions(robot, x, q) - measured, axis=2).sum(axis=1)

    def run_pyswarms():
        np.random.seed(0)  # pyswarms draws from numpy's global generator
        opt = pyswarms.single.GlobalBestPSO(
            n_particles=200, dimensions=24, options={"c1": 1.49, "c2": 1.49, "w": 0.6}, bounds=(lower, upper)
        )
        return opt.optimize(matrix_fitness, iters=200, verbose=False)

    import logging

    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    best_cost, _ = run_pyswarms()  # warm-up
    pso_aco()
    from calsim.models import threads

    t_py, t_aco, t_aco1 = [], [], []
    for _ in range(max(3, runs // 2)):  # interleaved: the same load on all three
        start = time.perf_counter()
        run_pyswarms()
        t_py.append(time.perf_counter() - start)
        start = time.perf_counter()
        pso_aco()  # kernels on two threads when a core is free (models/threads.py)
        t_aco.append(time.perf_counter() - start)
        with threads.limited_kernel_threads(1):
            start = time.perf_counter()
            pso_aco()
            t_aco1.append(time.perf_counter() - start)
    out.update(
        {
            "pso_aco_median_s": float(np.median(t_aco)),
            "pyswarms_version": pyswarms.__version__,
            "pyswarms_gbest_median_s": float(np.median(t_py)),
            "pyswarms_final_fitness": float(best_cost),
            "pso_aco_speedup_vs_pyswarms": float(np.median(t_py) / np.median(t_aco)),
            "pso_aco_speedup_vs_pyswarms_per_pair": [p / a for p, a in zip(t_py, t_aco)],
            "pso_aco_one_thread_median_s": float(np.median(t_aco1)),
            "pso_aco_one_thread_speedup_vs_pyswarms": float(np.median(t_py) / np.median(t_aco1)),
            "target_speedup_vs_pyswarms": 12.0,
            "load_average_1min_at_start_end": [load_before, os.getloadavg()[0]],
        }
    )
    return out


def bench_cmaes(problem, runs: int) -> dict:
    """``cmaes`` (population 50, repair + penalty) beside its configuration before issue 22
    (population 13, pycma's BoundTransform), interleaved, same seeds, 40,000 evaluations each."""
    from calsim.optim.cmaes import CMAES
    from calsim.optim.registry import get_method

    new, before = get_method("cmaes").identifier, CMAES(popsize=None, bounds="library")
    new.solve(problem, rng=np.random.default_rng(0), budget=200)  # import pycma untimed
    times: dict[str, list[float]] = {"new": [], "before": []}
    fits: dict[str, list[float]] = {"new": [], "before": []}
    for seed in range(runs):
        for key, ident in (("before", before), ("new", new)):
            start = time.perf_counter()
            res = ident.solve(problem, rng=np.random.default_rng(seed))
            times[key].append(time.perf_counter() - start)
            fits[key].append(float(res.fun))
    return {
        "runs": runs,
        "cmaes_median_s": float(np.median(times["new"])),
        "cmaes_before_median_s": float(np.median(times["before"])),
        "speedup": float(np.median(times["before"]) / np.median(times["new"])),
        "target_s": 1.0,
        "cmaes_mean_fitness_mm": float(np.mean(fits["new"])),
        "cmaes_before_mean_fitness_mm": float(np.mean(fits["before"])),
        "cmaes_fitness_range_mm": [min(fits["new"]), max(fits["new"])],
        "cmaes_before_fitness_range_mm": [min(fits["before"]), max(fits["before"])],
        "config": repr(new),
        "config_before": repr(before),
    }


def bench_models(repeats: int, particles: int = 200) -> dict:
    """Each identification model (optim/idmodels) on the seed's case: eq.-(1) fitness throughput of a
    200-particle batch (as a swarm calls it) and LM wall time, beside ``dh``'s.

    LM runs interleaved with ``dh`` (the ratio is to the dh solve timed next to it). The baseline
    beside it is the same solve the way it ran before issue 22: the identifiable basis analysed on
    every solve (SVD + pivoted QR) and the BLAS on its default threads.
    """
    import calsim.optim.local as local
    from calsim.optim.idmodels import MODELS
    from calsim.optim.problem import Problem
    from calsim.optim.registry import solve

    robot, data, _ = _seed_problem()
    out = {"case": "seed Table-2, 20 poses, noise-free; fitness batch of 200 parameter vectors", "models": {}}
    dh = Problem.from_dataset(robot, data, model="dh")

    def lm(problem):
        return solve("lm", problem, rng=np.random.default_rng(0))

    def lm_before(problem):
        local._BASES.pop(problem, None)  # analysed again, as on every solve before
        small = local.SMALL_ROWS
        local.SMALL_ROWS = -1  # no single-thread block
        try:
            return lm(problem)
        finally:
            local.SMALL_ROWS = small

    runs = max(5, min(repeats, 30))
    for name in [m + suffix for m in MODELS for suffix in ("", "+compliance")]:
        problem = Problem.from_dataset(robot, data, model=name, payload_kg=10.0)
        x = np.random.default_rng(0).uniform(problem.free_lower, problem.free_upper, (particles, problem.n_free)) * 0.1
        t_fit = median_seconds(lambda: problem.fitness(x), max(5, repeats // 4))
        lm(problem), lm(dh), lm_before(problem)  # warm-up
        times = {"model": [], "dh": [], "before": []}
        for _ in range(runs):  # interleaved: the same load on all three
            for key, fn, arg in (("dh", lm, dh), ("model", lm, problem), ("before", lm_before, problem)):
                start = time.perf_counter()
                fn(arg)
                times[key].append(time.perf_counter() - start)
        med = {k: float(np.median(v)) for k, v in times.items()}
        out["models"][name] = {
            "n_params": problem.n_params,
            "eq1_fitness_evals_per_s": particles * problem.n_poses / t_fit,
            "fitness_batch_median_s": t_fit,
            "lm_median_s": med["model"],
            "lm_dh_beside_median_s": med["dh"],
            "lm_ratio_to_dh": med["model"] / med["dh"],
            "lm_ratio_target": 3.0,
            "lm_baseline_per_solve_analysis_median_s": med["before"],
        }
    return out


def bench_recording(repeats: int) -> dict:
    """``calsim run`` (defaults: pso-aco, 20 + 200 poses) with and without its recording, interleaved."""
    import subprocess
    import sys
    import tempfile

    from .calibrate_cmd import execute_run

    runs = max(3, min(repeats, 9))
    times = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs + 1):
            for record in (False, True):
                start = time.perf_counter()
                execute_run(Path(tmp) / f"{k}-{record}", record=record, quiet=True, echo=False)
                if k:  # the first round warms caches (numba, imports)
                    times[record].append(time.perf_counter() - start)
        size = (Path(tmp) / f"{runs}-True" / "run.rrd").stat().st_size
        # the command as a user runs it: a fresh process each time
        cli = {True: [], False: []}
        for k in range(runs):
            for record in (False, True):
                args = [sys.executable, "-m", "calsim.cli.main", "run", "--out", str(Path(tmp) / f"cli{k}-{record}"), "--quiet"]
                start = time.perf_counter()
                subprocess.run(args + ([] if record else ["--no-record"]), check=True, capture_output=True)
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


STARTUP_COMMANDS = {"help": ["--help"], "methods": ["methods"], "run --no-record": ["run", "--no-record", "--quiet"]}


def bench_startup(repeats: int) -> dict:
    """Whole ``calsim`` processes, as a user starts them: medians of >= 5 runs, commands interleaved.

    One untimed round first fills the numba on-disk cache and the OS file cache.
    """
    import subprocess
    import sys
    import tempfile

    runs = max(5, min(repeats, 9))
    times = {name: [] for name in STARTUP_COMMANDS}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs + 1):
            for name, args in STARTUP_COMMANDS.items():
                if args[0] == "run":
                    args = [*args, "--out", str(Path(tmp) / f"run{k}")]
                start = time.perf_counter()
                subprocess.run([sys.executable, "-m", "calsim.cli.main", *args], check=True, capture_output=True, cwd=tmp)
                if k:
                    times[name].append(time.perf_counter() - start)
    return {"runs": runs, "median_s": {name: float(np.median(t)) for name, t in times.items()}, "min_s": {name: float(np.min(t)) for name, t in times.items()}}


def bench_study(repeats: int) -> dict:
    from calsim.optim.studies.bench import bench_study as run  # the engine: imported when the section runs

    return run(repeats)


def bench_scaling(repeats: int) -> dict:
    from calsim.optim.studies.bench_scaling import bench_scaling as run  # simulates: imported when the section runs

    return run(repeats)


SECTIONS = {"kinematics": bench_kinematics, "identifiers": bench_identifiers, "models": bench_models, "recording": bench_recording, "study": bench_study, "startup": bench_startup, "scaling": bench_scaling}


@app.command()
def bench(
    out: Annotated[Path, typer.Option("--out", help="JSON file for the figures.")] = Path("bench.json"),
    repeats: Annotated[int, typer.Option(help="Timed repetitions per figure (median reported).")] = 200,
    only: Annotated[str, typer.Option(help="Comma-separated sections to run (default: all).")] = "",
    quiet: Annotated[bool, typer.Option(help=QUIET_HELP)] = False,
) -> None:
    """Measure throughput and wall times; print them and write them to --out."""
    outputs.check_target(out)
    if repeats < 1:
        raise typer.BadParameter(f"--repeats must be at least 1, got {repeats}")
    names = [s.strip() for s in only.split(",") if s.strip()] or list(SECTIONS)
    unknown = [s for s in names if s not in SECTIONS]
    if unknown:
        raise typer.BadParameter(f"unknown bench section(s) {', '.join(unknown)}; choose from {', '.join(SECTIONS)}")
    results = {"machine": {"python": platform.python_version(), "processor": platform.processor(), "cpus": _cpus()}}
    for name in names:
        if not quiet:
            typer.echo(f"bench {name} ...")
        results[name] = SECTIONS[name](repeats)
        if not quiet:
            typer.echo(json.dumps(results[name], indent=2))
    outputs.write_files({out: json.dumps(results, indent=2) + "\n"})
    typer.echo(f"wrote {out}")


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
