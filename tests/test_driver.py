"""The population driver (optim/driver.py) owns the budget, the history, the callback and the Result."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from calsim.files.exceptions import InputError
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim.budget import planned_iterations
from calsim.optim.driver import PopulationMethod, Row, drive
from calsim.optim.global_methods import GeneticAlgorithm, GreyWolf
from calsim.optim.problem import Problem
from calsim.optim.registry import METHODS, Swarm
from calsim.optim.result import StopReason

DATA = Path(__file__).resolve().parent.parent / "data"


@dataclass(frozen=True)
class Resample:
    """A toy population method: 10 random points, then 7 fresh ones per iteration; the answer is the best seen."""

    start: int = 10
    per_iteration: int = 7
    configured: int = 4

    def minimum_budget(self, n_free):
        return self.start

    def planned_iterations(self, budget, n_free):
        return planned_iterations(budget, self.start, self.per_iteration, self.configured)

    def run_config(self, budget, iterations):
        return {"budget": budget, "iterations": iterations}

    def steps(self, problem, evaluate, rng, iterations):
        x = rng.uniform(problem.free_lower, problem.free_upper, (self.start, problem.n_free))
        f = evaluate(x)
        k = int(np.argmin(f))
        best_x, best_f = x[k], float(f[k])
        for _ in range(iterations):
            x = rng.uniform(problem.free_lower, problem.free_upper, (self.per_iteration, problem.n_free))
            f = evaluate(x)
            k = int(np.argmin(f))
            if f[k] < best_f:
                best_x, best_f = x[k], float(f[k])
            yield Row(best_f, float(np.mean(f[np.isfinite(f)])), best_x)
        return best_x, best_f


@pytest.fixture(scope="module")
def problem():
    return Problem.from_dataset(load_robot("kr10-paper"), read_dataset(DATA / "table2-n20.csv"))


def test_the_driver_spends_the_budget_exactly_with_a_partial_last_iteration(problem):
    seen = []
    res = drive(Resample(), problem, rng=np.random.default_rng(0), callback=lambda i, b: seen.append((i, b)), name="resample", budget=40)
    # 10 to start, then ceil(30 / 7) = 5 iterations of 7: the fifth evaluates only 2 of its points
    assert res.nit == 5 and res.nfev == 40 and res.history.nfev.tolist() == [17, 24, 31, 38, 40]
    assert res.method == "resample" and res.status is StopReason.MAX_EVALUATIONS
    assert seen == [(i + 1, b) for i, b in enumerate(res.history.best.tolist())]  # one callback per row, with its best
    assert res.config == {"budget": 40, "iterations": 5}
    # the answer is the same draws scored independently: the best of all 40 evaluated points
    rng = np.random.default_rng(0)
    draws = [rng.uniform(problem.free_lower, problem.free_upper, (m, problem.n_free)) for m in (10, 7, 7, 7, 7, 7)]
    evaluated = np.concatenate(draws)[:40]
    assert res.fun == float(problem.fitness(evaluated).min())
    assert np.array_equal(res.x, problem.full(evaluated[int(np.argmin(problem.fitness(evaluated)))]))
    assert np.array_equal(res.history.best_x[-1], res.x) and res.history.best_x.shape == (5, problem.n_params)


def test_without_a_budget_the_driver_runs_the_configured_iterations(problem):
    res = drive(Resample(), problem, rng=np.random.default_rng(1), name="resample", budget=None)
    assert res.nit == 4 and res.nfev == 10 + 4 * 7 and res.status is StopReason.MAX_ITERATIONS


def test_a_budget_below_the_starting_population_is_refused_before_the_method_starts(problem):
    started = []

    class Spy(Resample):
        def steps(self, *args):
            started.append(True)
            return super().steps(*args)

    with pytest.raises(InputError, match="does not cover the starting population of 10"):
        drive(Spy(), problem, rng=np.random.default_rng(0), name="resample", budget=9)
    assert started == []


def test_a_run_that_ends_with_its_starting_population_has_no_trace(problem):
    res = drive(Resample(), problem, rng=np.random.default_rng(0), name="resample", budget=10)
    assert res.nit == 0 and res.nfev == 10 and res.history.best.size == 0 and res.history.best_x is None


@pytest.mark.parametrize("identifier", [GeneticAlgorithm(), GreyWolf(), *(m.identifier for m in METHODS.values() if isinstance(m.identifier, Swarm))], ids=repr)
def test_the_population_methods_plug_into_the_driver(identifier):
    assert isinstance(identifier, PopulationMethod)
