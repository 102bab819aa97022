"""``calsim bench`` figure for issue 22 item 3: CMA-ES at 40,000 evaluations, the registered
configuration beside today's, in one run.

The case is the seed's (Table-2 errors, 20 poses, noise-free, pose seed 0: the case of
``calsim bench``'s identifiers section and of the README's Table 3). Each configuration runs the
same seeds 0 .. runs-1, interleaved run by run so that a busy spell of the shared machine hits
all of them, each run timed whole (wall, ``time.perf_counter``) and its final eq. (1) kept.
The runs execute on one BLAS thread, as ``calibrate`` runs every problem of this size
(models/threads.py). Configurations:

- ``new``: the registered ``cmaes`` (fcmaes's compiled CMA-ES, population 50, docs/budgets.md);
- ``today``: the configuration it replaced, ``CMAES(library="pycma", popsize=50)``;
- ``cyberagent``: the same loop on CyberAgent's ``cmaes`` package, when it is installed (the
  ``bench`` extra), for its per-generation cost.

``per_generation_ms``: median wall time divided by the generations of a run (40,000 / 50 = 800).
"""

from __future__ import annotations

import os
import time

import numpy as np

TARGET_S = 1.0  # issue 22 item 3: at most 1 s per run at 40,000 evaluations
BUDGET = 40_000


def seed_problem():
    """The seed's case: kr10-paper, Table-2 errors, 20 poses, noise-free, pose seed 0."""
    from calsim.models.error_sets import make_error_table
    from calsim.models.robot import load_robot
    from calsim.optim.problem import Problem
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    robot = load_robot("kr10-paper")
    data = simulate(robot, make_error_table("table2", robot.n_joints), 20, noise=IsotropicNoise(0.0), seed=0)
    return Problem.from_dataset(robot, data)


def configurations() -> dict:
    """Name -> identifier; ``cyberagent`` only where CyberAgent's ``cmaes`` is importable."""
    from importlib.util import find_spec

    from calsim.optim.cmaes import CMAES
    from calsim.optim.registry import get_method

    out = {"new": get_method("cmaes").identifier, "today": CMAES(library="pycma", popsize=50)}
    if find_spec("cmaes") is not None:
        out["cyberagent"] = CMAES(library="cmaes", popsize=50)
    return out


def bench_cmaes(runs: int = 6, problem=None, budget: int = BUDGET) -> dict:
    """Side-by-side figure (module docstring): per configuration, median wall s, mean / range of eq. (1) mm."""
    from calsim.models.threads import single_blas_thread

    problem = seed_problem() if problem is None else problem
    configs = configurations()
    load_before = os.getloadavg()[0]
    times: dict[str, list[float]] = {name: [] for name in configs}
    fits: dict[str, list[float]] = {name: [] for name in configs}
    with single_blas_thread():
        for ident in configs.values():  # imports and compiled kernels, untimed
            ident.solve(problem, rng=np.random.default_rng(0), budget=2 * ident.population(problem.n_free))
        for seed in range(runs):
            for name, ident in configs.items():
                start = time.perf_counter()
                res = ident.solve(problem, rng=np.random.default_rng(seed), budget=budget)
                times[name].append(time.perf_counter() - start)
                fits[name].append(float(res.fun))
    out = {"case": "seed Table-2, 20 poses, noise-free, pose seed 0", "runs": runs, "budget": budget, "target_s": TARGET_S}
    for name, ident in configs.items():
        median = float(np.median(times[name]))
        out[name] = {
            "config": repr(ident),
            "median_s": median,
            "per_generation_ms": 1e3 * median / ident.planned_iterations(budget, problem.n_free),
            "mean_fitness_mm": float(np.mean(fits[name])),
            "fitness_range_mm": [min(fits[name]), max(fits[name])],
            "fitness_mm": fits[name],
        }
    new, today = out["new"], out["today"]
    out["speedup_vs_today"] = today["median_s"] / new["median_s"]
    out["within_today_spread"] = today["fitness_range_mm"][0] <= new["mean_fitness_mm"] <= today["fitness_range_mm"][1]
    out["meets_target_s"] = new["median_s"] <= TARGET_S
    out["load_average_1min_at_start_end"] = [load_before, os.getloadavg()[0]]
    return out
