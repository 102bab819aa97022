"""Large campaigns (issue 28, item 7): the fast paths give what the direct ones give.

The minimum-norm export and --model auto's fold solves go through the R factor of [J r] above
COMPRESS_ROWS rows; they are checked against the direct path (the threshold raised) and the fold
solve against the normal equations. The per-pose caches of the models keep several pose sets
and must give the numbers each set gives computed afresh.
"""

import sys

import numpy as np
import pytest

from calsim.models.error_sets import make_error_table
from calsim.models.robot import load_robot
from calsim.optim import exported, model_selection, problem as problem_module
from calsim.optim.identifiability import _column_scales
from calsim.optim.idmodels import base as model_base
from calsim.optim.problem import Problem
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

N_POSES = 1200  # 3,600 rows: above COMPRESS_ROWS (3,000)


@pytest.fixture(scope="module")
def campaign():
    robot = load_robot("kr10-paper")
    data = simulate(robot, make_error_table("table2", 6), N_POSES, noise=IsotropicNoise(0.01), seed=3)
    return robot, data


def test_minimum_norm_through_the_r_factor_is_the_direct_minimum_norm(campaign, monkeypatch):
    from calsim.optim.local import LevenbergMarquardt

    robot, data = campaign
    problem = Problem.from_dataset(robot, data, model="joint-frames", estimate=("base", "tool"))
    assert 3 * problem.n_poses > exported.COMPRESS_ROWS
    x = LevenbergMarquardt().solve(problem).x
    fast = exported.minimum_norm(problem, x)
    monkeypatch.setattr(exported, "COMPRESS_ROWS", sys.maxsize)
    direct = exported.minimum_norm(problem, x)
    assert fast.kept_mm < 1e-9 and direct.kept_mm < 1e-9  # both keep the identified predictions
    # compared where the method measures: scaled units (optim/identifiability.py, 1 unit = 1 mm RMS at the target)
    scale, _ = _column_scales(problem.position_jacobian(direct.x).reshape(-1, problem.n_params), problem.length_mask)
    assert np.max(np.abs((fast.x - direct.x) * scale)) <= 1e-9 * np.max(np.abs(direct.x * scale))
    assert not np.allclose(fast.x, x, atol=1e-6)  # the step did move x along the null space: the check is not vacuous


@pytest.mark.parametrize("penalised", [None, "frames"])
def test_fold_solve_through_the_r_factor_is_the_ridge_solution(penalised):
    rng = np.random.default_rng(5)
    rows, cols = 4000, 12
    a = rng.standard_normal((rows, cols)) * rng.uniform(0.1, 10.0, cols)
    b = rng.standard_normal(rows)
    pen = None if penalised is None else np.arange(cols) < cols - 3  # the last three unpenalised, as frame blocks
    mus = np.array([0.0, 1e-3, 1.0, 50.0])
    assert rows > model_selection.COMPRESS_ROWS
    w = model_selection._solve(a, b, mus, pen)
    for k, mu in enumerate(mus):  # independent reference: the normal equations of |b + a w|^2 + mu |w_pen|^2
        weights = np.full(cols, mu) if pen is None else np.where(pen, mu, 0.0)
        ref = -np.linalg.solve(a.T @ a + np.diag(weights), a.T @ b)
        assert np.allclose(w[k], ref, rtol=1e-9, atol=1e-12)


def test_fold_solve_of_a_small_fold_takes_the_direct_path_bit_for_bit(monkeypatch):
    rng = np.random.default_rng(6)
    a, b, mus = rng.standard_normal((300, 8)), rng.standard_normal(300), np.array([0.0, 0.1])
    before = model_selection._solve(a, b, mus)
    monkeypatch.setattr(model_selection, "_packed", lambda *args: pytest.fail("a small fold was compressed"))
    assert np.array_equal(model_selection._solve(a, b, mus), before)


def test_chunked_compliance_jacobian_is_the_one_pass_jacobian_bit_for_bit(campaign, monkeypatch):
    robot, data = campaign
    problem = Problem.from_dataset(robot, data, model="joint-frames+compliance", estimate=("base", "tool"), payload_kg=10.0)
    x = np.random.default_rng(0).uniform(problem.lower, problem.upper) * 0.3
    monkeypatch.setattr(problem_module, "JACOBIAN_CHUNK", 256)  # 5 chunks: the caches hold each chunk's terms
    chunked = problem.jacobian(x)
    again = problem.jacobian(x)  # now from the kept pose sets
    monkeypatch.setattr(problem_module, "JACOBIAN_CHUNK", sys.maxsize)
    fresh = Problem.from_dataset(robot, data, model="joint-frames+compliance", estimate=("base", "tool"), payload_kg=10.0)
    assert np.array_equal(chunked, again)
    assert np.array_equal(chunked, fresh.jacobian(x))


def test_the_pose_set_cache_is_bounded_and_recomputes_what_it_dropped():
    calls = []

    def compute(q):
        calls.append(q.shape[0])
        return np.sin(q).sum(axis=1)

    cache: dict = {}
    sets = [np.full((k + 1, 2), 0.1 * k) for k in range(model_base.POSE_SETS_KEPT + 2)]
    first = [model_base.per_pose_set(cache, q, compute) for q in sets]
    assert len(cache) == model_base.POSE_SETS_KEPT and len(calls) == len(sets)
    assert np.array_equal(model_base.per_pose_set(cache, sets[-1], compute), first[-1]) and len(calls) == len(sets)  # kept
    assert np.array_equal(model_base.per_pose_set(cache, sets[0], compute), first[0]) and len(calls) == len(sets) + 1  # dropped, recomputed


def test_joint_frames_chain_cache_never_answers_for_another_x(campaign):
    robot, data = campaign
    problem = Problem.from_dataset(robot, data, model="joint-frames")
    model, q = problem.model, problem.poses.q[:50]
    rng = np.random.default_rng(2)
    x1, x2 = rng.uniform(-0.01, 0.01, (2, model.n_params))
    f1 = model.frames(x1, q).copy()
    model.jacobian(x2, q)
    f2 = model.frames(x2, q)
    fresh = type(model)(model.robot)
    assert np.array_equal(f2, fresh.frames(x2, q)) and np.array_equal(model.frames(x1, q), f1)
    assert not np.array_equal(f1, f2)
    with pytest.raises(ValueError):
        f2[0, 0, 0, 0] = 1.0  # the kept chain is read-only: a caller cannot spoil it


def test_the_bench_copy_keeps_every_digit(tmp_path):
    from calsim.optim.studies.bench_real import plain_copy

    src = tmp_path / "in.csv"
    src.write_text("Timestamp;a;b\n20200714163904;0,365141;-1,5708\n20200714163924;-0,000212669;2361,9831\n")
    out = plain_copy(src, tmp_path / "out.csv")
    assert out.read_text() == "Timestamp,a,b\n20200714163904,0.365141,-1.5708\n20200714163924,-0.000212669,2361.9831\n"
