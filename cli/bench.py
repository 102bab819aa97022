"""``calsim bench``: throughput and wall-time figures, written to a JSON file."""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from calsim.models import kinematics
from calsim.models.dataset import atomic_write_texts, check_writable
from calsim.models.robot import Robot, load_robot

from .app import app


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
    robot = load_robot("kr10-paper")
    rng = np.random.default_rng(0)
    errors = rng.uniform(-0.05, 0.05, (particles, robot.n_params))
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (poses, robot.n_joints))
    prepared = kinematics.prepare_poses(robot, q)
    measured = kinematics.positions(robot, np.zeros(robot.n_params), prepared)
    evals = particles * poses
    t_fast = median_seconds(lambda: kinematics.positions(robot, errors, prepared), repeats)
    t_fit = median_seconds(lambda: kinematics.distance_sum(robot, errors, prepared, measured), repeats)
    t_mat = median_seconds(lambda: matrix_positions(robot, errors, q), max(5, repeats // 10))
    return {
        "batch": {"particles": particles, "poses": poses},
        "positions_evals_per_s": evals / t_fast,
        "eq1_fitness_evals_per_s": evals / t_fit,
        "matrix_baseline_evals_per_s": evals / t_mat,
        "speedup_vs_matrix_baseline": t_mat / t_fast,
        "median_s": {"positions": t_fast, "eq1_fitness": t_fit, "matrix_baseline": t_mat},
    }


SECTIONS = {"kinematics": bench_kinematics}


@app.command()
def bench(
    out: Annotated[Path, typer.Option("--out", help="JSON file for the figures.")] = Path("bench.json"),
    repeats: Annotated[int, typer.Option(help="Timed repetitions per figure (median reported).")] = 200,
    only: Annotated[str, typer.Option(help="Comma-separated sections to run (default: all).")] = "",
) -> None:
    """Measure throughput and wall times; print them and write them to --out."""
    check_writable(out)
    names = [s for s in only.split(",") if s] or list(SECTIONS)
    unknown = [s for s in names if s not in SECTIONS]
    if unknown:
        raise typer.BadParameter(f"unknown bench section(s) {', '.join(unknown)}; choose from {', '.join(SECTIONS)}")
    results = {"machine": {"python": platform.python_version(), "processor": platform.processor(), "cpus": _cpus()}}
    for name in names:
        typer.echo(f"bench {name} ...")
        results[name] = SECTIONS[name](repeats)
        typer.echo(json.dumps(results[name], indent=2))
    atomic_write_texts({out: json.dumps(results, indent=2) + "\n"})
    typer.echo(f"wrote {out}")


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
