"""``calsim bench`` section ``kinematics``: forward-kinematics and eq.-(1) fitness throughput.

The batch a swarm evaluates: 200 parameter vectors x 20 poses of kr10-paper. The compiled
kernels (models/kinematics.py, models/dh_kernels.py) on one thread and on their parallel form,
and the fitness as it ran before issue 22 (models/kinematics_pairs.py, one thread: the baseline
of the issue's >= 2x target), interleaved call by call, beside the straightforward 4x4-matrix
product (``matrix_positions``).
"""

from __future__ import annotations

import time

import numpy as np

from calsim.models.robot import Robot, load_robot

from .bench_sections import load_average, median_seconds


def matrix_positions(robot: Robot, errors: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The straightforward baseline: broadcast 4x4 DH matrices over (P, N) and multiply them out.

    ``errors``: (P, 4J) DH errors; ``q``: (N, J) rad. Returns (P, N, 3) target positions, mm."""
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


def _fitness_before(robot: Robot, errors: np.ndarray, poses, measured: np.ndarray):
    """``kinematics.distance_sum`` as it ran before issue 22: numpy link terms, the pair-at-a-time kernel, one thread."""
    from calsim.models import kinematics, kinematics_pairs

    def call():
        out = np.empty(len(errors))
        terms = kinematics_pairs.link_terms(robot.dh, errors)
        tool = kinematics._tool_batch(None, robot, len(errors))
        kinematics_pairs.distance_kernel(*terms, poses.cos, poses.sin, tool, poses.shift, np.ascontiguousarray(measured), False, out)
        return out

    return call


def bench_kinematics(repeats: int, particles: int = 200, poses: int = 20) -> dict:
    """Pose-evaluations per second of positions and of the eq.-(1) fitness, one thread and two."""
    from calsim.models import dh_kernels, kinematics, threads  # numba

    robot = load_robot("kr10-paper")
    rng = np.random.default_rng(0)
    errors = rng.uniform(-0.05, 0.05, (particles, robot.n_params))
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (poses, robot.n_joints))
    prepared = kinematics.prepare_poses(robot, q)
    measured = kinematics.positions(robot, np.zeros(robot.n_params), prepared)

    evals = particles * poses
    load_before = load_average()
    # one thread vs the parallel kernels (forced: the figure of both cores, whatever the load) vs the
    # kernel before issue 22 on one thread, interleaved call by call
    times = {"positions_1": [], "positions_2": [], "fit_1": [], "fit_2": [], "fit_auto": [], "fit_before_1": []}
    calls = {
        "positions": lambda: kinematics.positions(robot, errors, prepared),
        "fit": lambda: kinematics.distance_sum(robot, errors, prepared, measured),
    }
    for fn in calls.values():
        fn()
        with threads.forced_parallel():
            fn()  # compile / warm both variants
    before = _fitness_before(robot, errors, prepared, measured)
    assert np.array_equal(before(), calls["fit"]())  # the same bits, or the comparison means nothing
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
        start = time.perf_counter()
        before()
        times["fit_before_1"].append(time.perf_counter() - start)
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
        "eq1_fitness_before_one_thread_evals_per_s": evals / med["fit_before_1"],
        "eq1_fitness_two_threads_vs_before_one_thread": med["fit_before_1"] / med["fit_2"],
        "eq1_fitness_two_threads_vs_before_one_thread_fastest_tenth": fastest_tenth["fit_before_1"] / fastest_tenth["fit_2"],
        "eq1_fitness_one_thread_vs_before_one_thread": med["fit_before_1"] / med["fit_1"],
        "target_two_threads_vs_before_one_thread": 2.0,  # issue 22
        "trig_in_kernel": dh_kernels.trig_in_kernel(False) and dh_kernels.trig_in_kernel(True),
        "threads": threads.kernel_threads(),
        "matrix_baseline_evals_per_s": evals / t_mat,
        "speedup_vs_matrix_baseline": t_mat / med["positions_1"],
        "median_s": {**med, "matrix_baseline": t_mat},
        "load_average_1min_at_start_end": [load_before, load_average()],
    }
