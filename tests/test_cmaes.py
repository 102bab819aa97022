"""CMA-ES from its libraries (optim/cmaes.py): the registered configuration, the loop's contract
on every library, numpy's state after loading fcmaes, and the side-by-side bench figure."""

import sys
from importlib.util import find_spec
from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim.cmaes import CMAES
from calsim.optim.problem import Problem
from calsim.optim.registry import get_method, solve

DATA = Path(__file__).resolve().parent.parent / "data"
# pycma (the configurations before, for calsim bench) takes seconds to import: slow; CyberAgent's cmaes: the bench extra
LIBRARIES = ["fcmaes", pytest.param("pycma", marks=pytest.mark.slow)] + (["cmaes"] if find_spec("cmaes") else [])


@pytest.fixture(scope="module")
def problem():
    return Problem.from_dataset(load_robot("kr10-paper"), read_dataset(DATA / "table2-n20.csv"))


def test_the_registered_cmaes_is_fcmaes_at_population_50_repaired_onto_the_box():
    ident = get_method("cmaes").identifier
    assert (ident.library, ident.popsize, ident.sigma0, ident.bounds) == ("fcmaes", 50, 0.5, "repair")
    assert ident.planned_iterations(40_000, 24) == 800


@pytest.mark.parametrize("library", LIBRARIES)
def test_every_library_meets_the_budget_in_the_box_reproducibly(library, problem):
    ident = CMAES(library=library)
    a = ident.solve(problem, rng=np.random.default_rng(3), budget=1_330)  # 26 whole generations and 30 of a 27th
    b = ident.solve(problem, rng=np.random.default_rng(3), budget=1_330)
    assert a.nfev == 1_330 and a.nit == 27 and a.history.nfev[-1] == 1_330
    assert np.array_equal(a.x, b.x) and np.array_equal(a.history.best, b.history.best)
    assert np.all(a.x >= problem.lower) and np.all(a.x <= problem.upper)
    assert a.fun == pytest.approx(float(problem.position_errors(a.x).sum()), rel=1e-12)  # eq. (1) recomputed
    assert a.config["library"] == library


def test_cmaes_reaches_the_noise_free_truth_on_the_seed_case(problem):
    # Table-2 errors, 20 poses, no noise: eq. (1) is 0 at the truth; docs/budgets.md reports
    # 5.5e-6 .. 6.2e-4 mm over seeds 0-5 at 40,000 evaluations (the bound leaves room for other builds)
    res = solve("cmaes", problem, rng=np.random.default_rng(1), budget=40_000)
    assert res.fun < 2e-3
    assert np.max(problem.position_errors(res.x)) < 5e-4  # every pose, not just the sum


def test_loading_fcmaes_leaves_numpy_printing_as_it_was(problem):
    # fcmaes's modules call np.set_printoptions(legacy="1.25") on import; a repr in a result
    # document must not depend on whether CMA-ES ran earlier in the process
    for name in [m for m in sys.modules if m == "fcmaes" or m.startswith("fcmaes.") and m != "fcmaes._fcmaes_ext"]:
        del sys.modules[name]  # so that their import-time code runs again
    before = np.get_printoptions()
    CMAES().solve(problem, rng=np.random.default_rng(0), budget=100)
    assert "fcmaes.cmaescpp" in sys.modules
    assert np.get_printoptions() == before
    assert repr(np.float64(0.5)) == repr(np.array(0.5)[()])  # and numpy's own repr is unchanged


def test_fcmaes_refuses_pycmas_bound_transform(problem):
    with pytest.raises(ValueError, match="pycma"):
        CMAES(bounds="library").solve(problem, rng=np.random.default_rng(0), budget=100)


@pytest.mark.slow  # pycma's import
def test_the_bench_figure_sets_the_registered_configuration_beside_todays(problem):
    from calsim.optim.studies.bench_cmaes import bench_cmaes

    out = bench_cmaes(runs=2, problem=problem, budget=500)
    today = CMAES(library="pycma", popsize=50).solve(problem, rng=np.random.default_rng(1), budget=500)
    assert out["today"]["fitness_mm"][1] == today.fun  # the same seeds, the same runs
    assert out["new"]["config"] == repr(get_method("cmaes").identifier)
    assert out["new"]["fitness_mm"][0] == solve("cmaes", problem, rng=np.random.default_rng(0), budget=500).fun
    assert out["speedup_vs_today"] == pytest.approx(out["today"]["median_s"] / out["new"]["median_s"])
    assert out["target_s"] == 1.0 and out["runs"] == 2
