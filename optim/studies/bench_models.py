"""``calsim bench`` section ``models``: each identification model's fitness throughput and LM wall time.

Each model of optim/idmodels (and its ``+compliance`` form) on the seed's case: eq.-(1) fitness
throughput of a 200-particle batch (as a swarm calls it) and LM wall time, beside ``dh``'s.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from .bench_sections import median_seconds, seed_problem

LM_RATIO_TARGET = 3.0  # issue 22: LM on any model within 3x of dh


def bench_models(repeats: int, particles: int = 200) -> dict:
    """LM runs interleaved with ``dh`` (the ratio is to the dh solve timed next to it). The baseline
    beside it is the same solve the way it ran before issue 22: the identifiable basis analysed on
    every solve (SVD + pivoted QR) and the BLAS on its default threads.
    """
    import calsim.optim.local as local
    from calsim.optim.idmodels import MODELS
    from calsim.optim.problem import Problem
    from calsim.optim.registry import solve

    robot, data, _ = seed_problem()
    out = {"case": "seed Table-2, 20 poses, noise-free; fitness batch of 200 parameter vectors", "models": {}}
    dh = Problem.from_dataset(robot, data, model="dh")

    def lm(problem):
        return solve("lm", problem, rng=np.random.default_rng(0))

    def lm_before(problem):
        local._BASES.pop(problem, None)  # analysed again, as on every solve before
        one_thread = local.single_blas_thread
        local.single_blas_thread = lambda active=True: contextlib.nullcontext()  # no single-thread block
        try:
            return lm(problem)
        finally:
            local.single_blas_thread = one_thread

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
            # on a busy machine: the ratio of the fastest runs, and the median of back-to-back pairs
            "lm_ratio_to_dh_fastest": min(times["model"]) / min(times["dh"]),
            "lm_ratio_to_dh_median_of_pairs": float(np.median(np.divide(times["model"], times["dh"]))),
            "lm_ratio_target": LM_RATIO_TARGET,
            "lm_baseline_per_solve_analysis_median_s": med["before"],
        }
    return out
