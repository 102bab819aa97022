"""The compiled swarm step against results recorded from the numpy step it replaced.

tests/data/swarm_reference.json was written by tests/data/make_swarm_reference.py from the
swarm core before the fused step (see that script). When the step was replaced both ran in one
environment and agreed bit for bit (the compiled loops do the same operations in the same order
and draw the same random numbers). The file was made in another environment than the one the
suite runs in now, so the comparison states tolerances (issue 17): the evaluation count exactly;
the answer, the best-fitness trace and the pheromone trace to 1e-9 relative (another build of
numpy / numba rounds the last digit differently; these runs are 15 iterations, too short for
such a difference to grow past it); the population-mean and diversity traces, reported figures
summed in a different order than numpy's pairwise sums, to 1e-9 relative too.
"""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim.problem import Problem
from calsim.optim.registry import METHODS
from calsim.optim.swarm import run_swarm

HERE = Path(__file__).resolve().parent
RTOL = 1e-9  # against a file made in another environment (docstring)
REFERENCE = json.loads((HERE / "data" / "swarm_reference.json").read_text())


@pytest.fixture(scope="module")
def problem():
    return Problem.from_dataset(load_robot("kr10-paper"), read_dataset(HERE.parent / REFERENCE["data"]))


@pytest.mark.parametrize("key", sorted(REFERENCE["runs"]))
def test_swarm_step_reproduces_the_recorded_numpy_step(key, problem):
    name, seed = key.split("/")
    ref = REFERENCE["runs"][key]
    config = replace(METHODS[name].identifier.config, particles=REFERENCE["particles"], iterations=REFERENCE["iterations"])
    res = run_swarm(problem, config, rng=np.random.default_rng(int(seed)), method=name, budget=None)
    assert res.nfev == ref["nfev"]
    np.testing.assert_allclose(res.x, ref["x"], rtol=RTOL, atol=0)
    np.testing.assert_allclose(res.fun, ref["fun"], rtol=RTOL, atol=0)
    np.testing.assert_allclose(res.history.best, ref["best"], rtol=RTOL, atol=0)
    np.testing.assert_allclose(res.history.mean, ref["mean"], rtol=RTOL, atol=0)
    if ref["pheromone"] is None:
        assert res.history.pheromone is None
    else:
        np.testing.assert_allclose(res.history.pheromone, ref["pheromone"], rtol=RTOL, atol=0)
    np.testing.assert_allclose(res.history.diversity, ref["diversity"], rtol=RTOL, atol=0)


def test_swarm_runs_are_bit_identical_within_one_environment(problem):
    config = replace(METHODS["pso-aco"].identifier.config, particles=REFERENCE["particles"], iterations=REFERENCE["iterations"])
    a, b = (run_swarm(problem, config, rng=np.random.default_rng(7), method="pso-aco", budget=None) for _ in range(2))
    assert a.x.tolist() == b.x.tolist() and a.history.best.tolist() == b.history.best.tolist() and a.nfev == b.nfev


def test_the_reference_covers_every_registered_swarm():
    swarms = {n for n, m in METHODS.items() if m.family == "swarm"}
    assert {k.split("/")[0] for k in REFERENCE["runs"]} == swarms  # a new swarm: record it with the script
