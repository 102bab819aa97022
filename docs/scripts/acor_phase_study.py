"""pso-acor with a closing phase of ACO_R alone (operators.ArchivePhase) on the dev cases (issue 22 item 5).

    python docs/scripts/acor_phase_study.py [--seeds 0-11] [SETTING ...]

Dev cases only, as pso-acor was tuned: kr10-paper, the Table-2 errors, 20 noise-free poses drawn
with seeds 101 and 102 (never the Table-3 case, whose poses use seed 0); 40,000 evaluations per
run, run seeds 0..11 by default. The settings run interleaved (seed by seed, case by case) and the
script prints mean / median / worst eq. (1) per setting, mm. docs/paper-to-implementation.md
(pso-acor row) quotes its output.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from calsim.models.error_sets import make_error_table
from calsim.models.robot import load_robot
from calsim.optim import operators as op
from calsim.optim import registry
from calsim.optim.problem import Problem
from calsim.optim.swarm import Swarm
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

CASES = (101, 102)
BUDGET = 40_000


def closing(fraction: float, xi: float = 0.85, **fields):
    """pso-acor whose last ``fraction`` of the iterations is ACO_R alone, kernel width factor ``xi``."""
    return Swarm(registry.PSO_ACOR, finish=op.ArchivePhase(fraction=fraction, archive=op.SolutionArchive(k=40, xi=xi), **fields))


SETTINGS = {
    "pso-acor": lambda: "pso-acor",
    "cmaes": lambda: "cmaes",
    "last-5%-xi2": lambda: closing(0.05, xi=2.0),
    "last-10%-xi2": lambda: closing(0.10, xi=2.0),
    "last-20%": lambda: closing(0.20),
    "last-30%": lambda: closing(0.30),
    "last-50%": lambda: closing(0.50),
}


def dev_problem(case: int) -> Problem:
    robot = load_robot("kr10-paper")
    return Problem.from_dataset(robot, simulate(robot, make_error_table("table2", robot.n_joints), 20, noise=IsotropicNoise(0.0), seed=case))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("settings", nargs="*", default=["pso-acor", "cmaes", "last-5%-xi2", "last-10%-xi2", "last-30%"], choices=list(SETTINGS))
    parser.add_argument("--seeds", default="0-11", help="run seeds, 'first-last'")
    args = parser.parse_args()
    first, last = (int(s) for s in args.seeds.split("-"))
    problems = {case: dev_problem(case) for case in CASES}
    finals: dict[str, list[float]] = {name: [] for name in args.settings}
    start = time.perf_counter()
    for seed in range(first, last + 1):
        for case in CASES:
            for name in args.settings:
                res = registry.solve(SETTINGS[name](), problems[case], rng=np.random.default_rng(seed), budget=BUDGET)
                assert res.nfev == BUDGET, (name, case, seed, res.nfev)
                finals[name].append(float(res.fun))
    print(f"{len(CASES)} dev cases x seeds {first}-{last}, {BUDGET} evaluations, {time.perf_counter() - start:.0f} s")
    for name, values in finals.items():
        v = np.array(values)
        print(f"{name:14s} runs {len(v):3d}  mean {v.mean():.3g}  median {np.median(v):.3g}  worst {v.max():.3g} mm")


if __name__ == "__main__":
    main()
