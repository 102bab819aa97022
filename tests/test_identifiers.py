"""Every registered identifier on the seed's noise-free Table-2 case, plus method-specific checks."""

from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import read_dataset
from calsim.models.error_sets import make_error_table
from calsim.models.robot import load_robot
from calsim.optim.metrics import truth_errors
from calsim.optim.problem import Problem
from calsim.optim.budget import DEFAULT_BUDGET
from calsim.optim.registry import METHODS, solve
from calsim.optim.result import StopReason
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture(scope="module")
def table2_problem():
    return Problem.from_dataset(load_robot("kr10-paper"), read_dataset(DATA / "table2-n20.csv"))


@pytest.fixture(scope="module")
def first_runs(table2_problem):
    return {name: solve(name, table2_problem, rng=np.random.default_rng(0)) for name in METHODS}


SAME_SEED_BUDGET = 3_001  # reproducibility holds at any budget; 3,001 ends inside an iteration of the swarms (200 + k x 200 or 241)


@pytest.mark.parametrize("name", list(METHODS))
def test_same_seed_gives_the_identical_result(name, table2_problem):
    first, again = (solve(name, table2_problem, rng=np.random.default_rng(0), budget=SAME_SEED_BUDGET) for _ in range(2))
    assert np.array_equal(again.x, first.x) and np.array_equal(again.history.best, first.history.best)
    assert again.fun == first.fun and again.nfev == first.nfev


@pytest.mark.parametrize("name", list(METHODS))
def test_result_beats_the_zero_error_start_with_right_shapes(name, table2_problem, first_runs):
    res = first_runs[name]
    start = float(table2_problem.fitness(np.zeros(table2_problem.n_free)))
    assert res.fun < 0.5 * start
    assert res.x.shape == (24,) and res.identified.shape == (24,)
    # fun is eq. (1) of the returned x, in mm
    assert res.fun == pytest.approx(float(table2_problem.position_errors(res.x).sum()), rel=1e-9)
    assert len(res.history.best) == res.nit >= 1
    assert res.history.best[-1] == pytest.approx(res.fun, rel=1e-12)  # the trace ends at the answer
    if METHODS[name].family in ("swarm", "global"):
        assert np.all(np.diff(res.history.best) <= 1e-12)  # best-so-far never rises
    assert isinstance(res.status, StopReason) and res.nfev > 0
    if METHODS[name].family in ("swarm", "global"):  # LM is unbounded: its basis absorbs dependent errors
        assert np.all(res.x >= table2_problem.lower - 1e-12) and np.all(res.x <= table2_problem.upper + 1e-12)


def test_lm_reaches_the_noise_floor():
    # docs/design.md: N = 20, sigma = 0.01 mm -> held-out mean error 0.012 mm (mean of 10 seeds)
    robot, table = load_robot("kr10-paper"), make_error_table("table2", 6)
    means = []
    for s in range(10):
        data = simulate(robot, table, 20, noise=IsotropicNoise(0.01), seed=100 + s)
        held_out = simulate(robot, table, 500, noise=IsotropicNoise(0.0), seed=1000 + s)
        res = solve("lm", Problem.from_dataset(robot, data), rng=np.random.default_rng(s))
        means.append(truth_errors(robot, res.x, held_out).mean())
    assert abs(np.mean(means) / 0.012 - 1) <= 0.10


def test_lm_reports_the_non_identifiable_parameters_as_not_identified(first_runs):
    res = first_runs["lm"]
    assert res.identified.sum() == 19
    assert np.all(res.x[~res.identified] == 0.0)


def test_pso_aco_with_the_papers_settings_meets_table3(table2_problem):
    # the paper's reading: 200 particles x 200 iterations (48,400 evaluations with eqs. 2-3), no budget cap
    fits = [solve("pso-aco", table2_problem, rng=np.random.default_rng(s), budget=None).fun for s in range(6)]
    assert np.mean(fits) <= 3.12


def test_swarm_history_has_pheromone_only_where_the_method_has_one(first_runs):
    assert first_runs["pso-aco"].history.pheromone is not None
    assert first_runs["pso"].history.pheromone is None
    assert first_runs["pso"].history.diversity is not None


def test_lm_trace_holds_its_iterates_ending_at_the_answer(first_runs):
    res = first_runs["lm"]
    assert res.history.best_x.shape == (res.nit, 24)
    assert np.array_equal(res.history.best_x[-1], res.x)


@pytest.mark.parametrize("name", [n for n, m in METHODS.items() if m.family == "swarm" or n in ("de", "ga", "gwo", "cmaes")])
def test_planned_iterations_match_the_history_rows(name, first_runs):
    planned = METHODS[name].identifier.planned_iterations(DEFAULT_BUDGET, 24)
    assert planned == first_runs[name].nit == len(first_runs[name].history.best)
