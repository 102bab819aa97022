"""Equal evaluation budgets (optim/budget.py), the per-iteration evaluation count, CMA-ES seeding,
and the convergence milestones of ``compare``."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import read_dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.optim.budget import Evaluations
from calsim.optim.problem import Problem
from calsim.optim.registry import METHODS, PSO_ACO, solve
from calsim.optim.result import History
from calsim.optim.studies.compare import evaluations_to_reach, milestones
from calsim.optim.swarm import run_swarm

DATA = Path(__file__).resolve().parent.parent / "data"
BUDGET = 2_000
BUDGETED = [n for n, m in METHODS.items() if m.family in ("swarm", "global", "memetic")]


@pytest.fixture(scope="module")
def problem():
    return Problem.from_dataset(load_robot("kr10-paper"), read_dataset(DATA / "table2-n20.csv"))


@pytest.fixture(scope="module")
def small_runs(problem):
    return {name: solve(name, problem, rng=np.random.default_rng(1), budget=BUDGET) for name in METHODS}


@pytest.mark.parametrize("name", BUDGETED)
def test_every_global_method_stops_at_the_budget(name, small_runs):
    res = small_runs[name]
    assert res.nfev <= BUDGET
    if METHODS[name].family != "memetic":  # the memetic keeps a reserve for its polish, see optim/local.py
        assert res.nfev == BUDGET  # a partial last iteration spends the remainder exactly
    assert res.config.get("budget", res.config.get("first", {}).get("budget")) is not None


@pytest.mark.parametrize("name", list(METHODS))
def test_history_counts_the_evaluations_up_to_the_result(name, small_runs):
    h = small_runs[name].history
    assert h.nfev is not None and len(h.nfev) == len(h.best) == small_runs[name].nit
    assert np.all(np.diff(h.nfev) >= 0) and h.nfev[0] > 0
    assert h.nfev[-1] == small_runs[name].nfev
    assert np.all(np.isfinite(h.mean))  # a partial last iteration averages only what it evaluated


def test_a_counted_fitness_never_evaluates_past_its_budget(problem):
    calls = []
    evaluate = Evaluations(lambda x: calls.append(len(x)) or problem.fitness(x), 250)
    x = np.zeros((200, problem.n_free))
    first, second = evaluate(x), evaluate(x)
    assert calls == [200, 50] and evaluate.nfev == 250 and evaluate.exhausted
    assert np.all(np.isfinite(first)) and np.all(np.isfinite(second[:50])) and np.all(np.isinf(second[50:]))
    assert np.all(np.isinf(evaluate(x)))  # nothing left: nothing evaluated
    assert calls == [200, 50]


def test_without_a_budget_a_swarm_runs_its_configured_iterations(problem):
    config = replace(PSO_ACO, particles=50, iterations=10)
    res = run_swarm(problem, config, rng=np.random.default_rng(0), budget=None)
    # 50 to start, then per iteration 50 moved + round(0.2 * 50) = 10 perturbed + 1 eq.-(2) candidate
    assert res.nit == 10 and res.nfev == 50 + 10 * (50 + 10 + 1)
    assert res.history.nfev.tolist() == [50 + 61 * (t + 1) for t in range(10)]


def test_a_budget_sets_the_iteration_count_and_splits_the_last_iteration(problem):
    config = replace(PSO_ACO, particles=50, iterations=10)
    res = run_swarm(problem, config, rng=np.random.default_rng(0), budget=300)
    # 50 + 4 x 61 = 294: a fifth iteration evaluates only 6 of its moved particles
    assert res.nit == 5 and res.nfev == 300 and res.history.nfev.tolist() == [111, 172, 233, 294, 300]


@pytest.mark.parametrize("name", ["pso", "de", "ga", "gwo", "cmaes", "pso-aco+lm"])
def test_a_budget_below_the_starting_population_is_refused(name, problem):
    with pytest.raises(InputError):
        solve(name, problem, rng=np.random.default_rng(0), budget=5)


def test_cmaes_is_a_pure_function_of_the_generator_it_is_given(problem):
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    a = solve("cmaes", problem, rng=np.random.default_rng(4), budget=1_300)
    b = solve("cmaes", problem, rng=np.random.default_rng(4), budget=1_300)
    c = solve("cmaes", problem, rng=np.random.default_rng(5), budget=1_300)
    assert np.array_equal(np.random.get_state()[1], before)  # numpy's global generator untouched
    assert np.array_equal(a.x, b.x) and a.fun == b.fun and np.array_equal(a.history.best, b.history.best)
    assert not np.array_equal(a.x, c.x)
    assert np.all(a.x >= problem.lower) and np.all(a.x <= problem.upper)
    assert a.fun == pytest.approx(float(problem.position_errors(a.x).sum()), rel=1e-12)


def _history(best, nfev):
    return History(np.array(best, float), np.array(best, float), nfev=np.array(nfev))


def test_milestones_report_the_first_crossing_of_each_level():
    h = _history([5.0, 2.0, 1.0, 0.5, 0.2, 0.1, 0.05], [100, 250, 400, 550, 700, 850, 1000])
    assert evaluations_to_reach(h, 1.0) == 400  # reaching the level counts
    assert evaluations_to_reach(h, 0.1) == 850
    assert evaluations_to_reach(h, 0.01) is None
    assert evaluations_to_reach(History(h.best, h.mean), 1.0) is None  # no evaluation count, no milestone


def test_milestones_take_the_median_over_the_runs_that_reached_the_level():
    class Run:
        def __init__(self, history):
            self.history = history

    runs = [
        Run(_history([3.0, 0.9, 0.09], [100, 200, 300])),  # 1 mm at 200, 0.1 mm at 300
        Run(_history([3.0, 2.0, 0.5], [100, 200, 300])),  # 1 mm at 300, never 0.1 mm
        Run(_history([0.8, 0.08, 0.01], [50, 90, 130])),  # 1 mm at 50, 0.1 mm at 90
        Run(_history([4.0, 3.0, 2.0], [100, 200, 300])),  # neither
    ]
    m = milestones(runs)
    assert m["evals_to_1mm_median"] == 200.0 and m["runs_to_1mm"] == 3
    assert m["evals_to_0.1mm_median"] == pytest.approx((300 + 90) / 2) and m["runs_to_0.1mm"] == 2


def test_compare_runs_every_method_at_one_budget_and_reports_milestones(cli, tmp_path):
    res = cli("compare", "--methods", "pso,cmaes,lm", "--runs", 2, "--budget", 1500, "--out", tmp_path)
    assert res.code == 0, res.err
    assert "budget: 1500 fitness evaluations" in res.out
    doc = json.loads((tmp_path / "compare.json").read_text())
    assert doc["budget"] == 1500
    rows = {r["method"]: r for r in doc["methods"]}
    assert rows["pso"]["nfev_max"] == rows["cmaes"]["nfev_max"] == 1500
    assert rows["lm"]["runs_to_1mm"] == 2 and rows["lm"]["evals_to_1mm_median"] <= rows["lm"]["nfev_median"]
    header = (tmp_path / "compare.csv").read_text().splitlines()[0]
    assert "evals_to_1mm_median" in header and "runs_to_0.1mm" in header
    assert "evals to 0.1 mm" in (tmp_path / "compare.md").read_text()


@pytest.mark.parametrize("budget", ["10", "x", "0"])
def test_compare_refuses_a_budget_it_cannot_run_before_writing(cli, tmp_path, budget):
    out = tmp_path / "cmp"
    res = cli("compare", "--methods", "pso,lm", "--runs", 2, "--budget", budget, "--out", out)
    assert res.code == 2 and "budget" in res.err and not out.exists()


def test_calibrate_takes_a_budget_and_the_papers_reading(cli, tmp_path):
    data = DATA / "table2-n20.csv"
    res = cli("calibrate", data, "--method", "pso-aco", "--budget", 1000, "--out", tmp_path / "a.json", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "a.json").read_text())
    assert doc["nfev"] == 1000 and doc["history_nfev"][-1] == 1000 and doc["config"]["budget"] == 1000
    res = cli("calibrate", data, "--method", "pso-aco", "--budget", "paper", "--out", tmp_path / "b.json", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "b.json").read_text())
    assert doc["nfev"] == 200 + 200 * (200 + 40 + 1) and doc["config"]["budget"] is None  # 200 x 200 as the paper


def test_a_study_carries_its_budget_and_an_old_study_runs_as_it_was_written():
    from calsim.optim.studies.runner import run_one
    from calsim.optim.studies.spec import build_study, check_definition, expand

    assert build_study({"poses": [10]}, {}).budget == 40_000
    assert build_study({"poses": [10]}, {"budget": "paper"}).budget is None
    for bad in (0, -5, "x", 2.5, True):
        with pytest.raises(InputError):
            build_study({"poses": [10]}, {"budget": bad})
    study = build_study({"poses": [10], "methods": ["pso"]}, {"repeats": 1, "budget": "700"})
    (run,) = expand(study)
    assert run.budget == 700 and run_one(run).nfev == 700
    old = {k: v for k, v in study.to_json().items() if k != "budget"}  # a study.json from before budgets
    (run,) = expand(check_definition(old, "study.json"))
    assert run.budget is None


@pytest.mark.slow  # 50,000 single-point evaluations, over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_sa_spends_a_budget_beyond_scipys_iteration_cap(problem):
    """Issue 17, defect 9: dual_annealing's default maxiter=1000 stopped sa near 48,000 evaluations
    (2 x 24 per annealing iteration) whatever the budget, and the result said the budget was met."""
    budget = 50_000
    res = solve("sa", problem, rng=np.random.default_rng(0), budget=budget)
    assert res.nfev == budget and res.status.name == "MAX_EVALUATIONS"


def test_sa_spends_a_budget_beyond_scipys_iteration_cap_with_two_free_parameters():
    """The same defect, in the default suite: with 2 free parameters scipy's 1,000 annealing
    iterations cost 2 x 2 evaluations each, so the old cap stopped at 4,001, below this budget."""
    small = Problem.from_dataset(load_robot("kr10-paper"), read_dataset(DATA / "table2-n20.csv"), free="dtheta2,dtheta3")
    assert small.n_free == 2
    budget = 5_000
    res = solve("sa", small, rng=np.random.default_rng(0), budget=budget)
    assert res.nfev == budget and res.status.name == "MAX_EVALUATIONS"


def test_budgets_beyond_the_limit_are_refused():
    from calsim.optim.budget import MAX_BUDGET, check_budget_limit

    check_budget_limit(MAX_BUDGET)
    with pytest.raises(InputError, match="at most 1e\\+08"):
        check_budget_limit(MAX_BUDGET + 1)
