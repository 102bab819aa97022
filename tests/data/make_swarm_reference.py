"""Writes swarm_reference.json: small runs of every registered swarm, recorded from the swarm core
as it stood before the fused step (commit 0989489, the per-iteration numpy implementation).

    python tests/data/make_swarm_reference.py

Each swarm runs 30 particles x 15 iterations on data/table2-n20.csv with seeds 0 and 7. The
test (tests/test_swarm_step.py) reruns the same configurations through today's core and
compares. Rerunning this script with a later core records that core instead: don't, unless the
results are meant to change. ``python tests/data/make_swarm_reference.py NAME ...`` records only the
named swarms (a newly registered one: pso-acor, recorded from the core of issue 22) and keeps the rest.
"""

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim.problem import Problem
from calsim.optim.registry import METHODS
from calsim.optim.swarm import run_swarm

HERE = Path(__file__).resolve().parent
PARTICLES, ITERATIONS, SEEDS = 30, 15, (0, 7)


def main(only=()):
    problem = Problem.from_dataset(load_robot("kr10-paper"), read_dataset(HERE.parent.parent / "data" / "table2-n20.csv"))
    out = {"particles": PARTICLES, "iterations": ITERATIONS, "data": "data/table2-n20.csv", "runs": {}}
    if only:
        out = json.loads((HERE / "swarm_reference.json").read_text())
    for name, entry in METHODS.items():
        if entry.family != "swarm" or (only and name not in only):
            continue
        config = replace(entry.identifier.config, particles=PARTICLES, iterations=ITERATIONS)
        for seed in SEEDS:
            res = run_swarm(problem, config, rng=np.random.default_rng(seed), method=name)
            h = res.history
            out["runs"][f"{name}/{seed}"] = {
                "x": res.x.tolist(), "fun": res.fun, "nfev": res.nfev,
                "best": h.best.tolist(), "mean": h.mean.tolist(),
                "diversity": None if h.diversity is None else h.diversity.tolist(),
                "pheromone": None if h.pheromone is None else h.pheromone.tolist(),
            }
    (HERE / "swarm_reference.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main(tuple(sys.argv[1:]))
