"""``calsim bench`` section ``identifiers``: wall times of the identifiers on the seed's case.

One function per figure (``FIGURES``): each takes the ``Case`` and returns its entries of the
section, merged in order. pso-aco in the paper's configuration beside pyswarms' GlobalBestPSO on
a 4x4-matrix fitness (the issue-22 target: >= 12x); pso-aco and LM at the default budget;
``cmaes`` beside the pycma configuration it replaced (bench_cmaes.py).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .bench_kinematics import matrix_positions
from .bench_sections import load_average, median_seconds, seed_problem

CASE = "seed Table-2, 20 poses, noise-free; pso-aco 200 particles x 200 iterations (48,400 evaluations)"
TARGET_SPEEDUP_VS_PYSWARMS = 12.0  # issue 22


@dataclass(frozen=True)
class Case:
    """What every figure measures on: the seed's robot, dataset and dh problem; ``runs`` timed runs per figure."""

    robot: object
    data: object
    problem: object
    runs: int


def _solve(name: str, problem, seed: int, **options):
    from calsim.optim.registry import solve

    return solve(name, problem, rng=np.random.default_rng(seed), **options)


def pso_aco_budget_figure(case: Case) -> dict:
    """pso-aco at the default budget (40,000 evaluations)."""
    seeds = iter(range(10**6))
    return {"pso_aco_budget_40000_median_s": median_seconds(lambda: _solve("pso-aco", case.problem, next(seeds)), case.runs)}


def cmaes_figure(case: Case) -> dict:
    """``cmaes`` (fcmaes, population 50) beside the pycma configuration it replaced and CyberAgent's
    ``cmaes`` where installed, interleaved, same seeds, 40,000 evaluations each (bench_cmaes.py)."""
    from .bench_cmaes import bench_cmaes

    cma = bench_cmaes(runs=min(case.runs, 6), problem=case.problem)
    return {"cmaes_budget_40000_median_s": cma["new"]["median_s"], "cmaes_vs_today": cma}


def lm_figure(case: Case) -> dict:
    """Levenberg-Marquardt (the same seed every run: it is deterministic)."""
    return {"lm_median_s": median_seconds(lambda: _solve("lm", case.problem, 0), max(case.runs, 20))}


def pyswarms_figure(case: Case) -> dict:
    """pso-aco in the paper's reading (200 particles x 200 iterations, no budget) beside pyswarms'
    GlobalBestPSO with the same swarm on the 4x4-matrix fitness, and pso-aco on one kernel thread.

    The three alternate run by run, so a busy spell of the machine hits all of them and their ratio
    holds even when the absolute times do not."""
    from calsim.models import threads

    seeds = iter(range(10**6))

    def pso_aco():
        return _solve("pso-aco", case.problem, next(seeds), budget=None)

    try:
        import pyswarms
    except ImportError:
        return {"pyswarms": "not installed (pip install '.[bench]')", "pso_aco_median_s": median_seconds(pso_aco, case.runs)}
    robot, q, measured = case.robot, case.data.q, case.data.points_mm
    lower, upper = case.problem.lower, case.problem.upper

    def matrix_fitness(x):
        return np.linalg.norm(matrix_positions(robot, x, q) - measured, axis=2).sum(axis=1)

    def run_pyswarms():
        np.random.seed(0)  # pyswarms draws from numpy's global generator
        opt = pyswarms.single.GlobalBestPSO(
            n_particles=200, dimensions=24, options={"c1": 1.49, "c2": 1.49, "w": 0.6}, bounds=(lower, upper)
        )
        return opt.optimize(matrix_fitness, iters=200, verbose=False)

    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    best_cost, _ = run_pyswarms()  # warm-up
    pso_aco()
    t_py, t_aco, t_aco1 = [], [], []
    for _ in range(max(3, case.runs // 2)):  # interleaved: the same load on all three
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
    return {
        "pso_aco_median_s": float(np.median(t_aco)),
        "pyswarms_version": pyswarms.__version__,
        "pyswarms_gbest_median_s": float(np.median(t_py)),
        "pyswarms_final_fitness": float(best_cost),
        "pso_aco_speedup_vs_pyswarms": float(np.median(t_py) / np.median(t_aco)),
        "pso_aco_speedup_vs_pyswarms_per_pair": [p / a for p, a in zip(t_py, t_aco)],
        "pso_aco_one_thread_median_s": float(np.median(t_aco1)),
        "pso_aco_one_thread_speedup_vs_pyswarms": float(np.median(t_py) / np.median(t_aco1)),
        "target_speedup_vs_pyswarms": TARGET_SPEEDUP_VS_PYSWARMS,
    }


# the section's figures, in the order they run; a new figure is one more function (Case) -> dict
FIGURES: tuple[Callable[[Case], dict], ...] = (pso_aco_budget_figure, cmaes_figure, lm_figure, pyswarms_figure)


def bench_identifiers(repeats: int, figures: tuple[Callable[[Case], dict], ...] = FIGURES) -> dict:
    """Each of ``figures`` on the seed's case, ``min(repeats, 15)`` (at least 3) timed runs each."""
    from calsim.optim.budget import DEFAULT_BUDGET

    load_before = load_average()
    robot, data, problem = seed_problem()
    case = Case(robot, data, problem, runs=max(3, min(repeats, 15)))
    out: dict = {"case": CASE, "pso_aco_median_s": None, "budget": DEFAULT_BUDGET, "runs": case.runs}
    for figure in figures:
        out.update(figure(case))
    out["load_average_1min_at_start_end"] = [load_before, load_average()]
    return out
