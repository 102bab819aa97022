"""Optimal pose selection: criteria against independent SVDs, the fast exchange formulas against direct
evaluation, optimality checks, degenerate pools, and the held-out gain over random pose sets."""

import itertools
import json
import math

import numpy as np
import pytest

from calsim.optim.studies.evaluations import evaluate_poses
from calsim.models.error_sets import length_mask, make_error_table, param_names
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.optim import pose_selection as ps
from calsim.optim.identifiability import robot_jacobian
from calsim.sim.poses import sample_poses
from calsim.sim.tracker import VirtualTracker

NAMES, MASK = param_names(6), length_mask(6)


@pytest.fixture(scope="module")
def paper():
    return load_robot("kr10-paper")


@pytest.fixture(scope="module")
def pool(paper):
    """300 collision-free candidate poses of kr10-paper and their nominal Jacobian (300, 3, 24)."""
    q = np.radians(sample_poses(VirtualTracker(paper, np.zeros((6, 4))), 300, np.random.default_rng(11)))
    return q, robot_jacobian(paper, q)


def direct(info, criterion, pool_mean):
    """Each criterion from an eigen-decomposition / inverse written out here (independent of the module)."""
    s = np.sqrt(np.clip(np.linalg.eigvalsh(info), 0, None))
    if criterion == "d":
        return 2 * np.sum(np.log(s))
    if criterion == "o3":
        return s[0]
    if criterion == "o4":
        return s[0] ** 2 / s[-1]
    if criterion == "i":
        return -np.trace(pool_mean @ np.linalg.inv(info))
    raise ValueError(criterion)


def test_criteria_match_the_singular_values_of_the_stacked_rows(rng):
    g = rng.normal(size=(20, 3, 7))
    info = np.einsum("mri,mrj->ij", g, g)
    s = np.linalg.svd(g.reshape(-1, 7), compute_uv=False)  # descending
    got = ps.criteria(info, 60)
    assert got["d"] == pytest.approx(2 * np.sum(np.log(s)))
    assert got["o1"] == pytest.approx(np.prod(s) ** (1 / 7) / math.sqrt(60))
    assert got["o3"] == pytest.approx(s[-1]) and got["o4"] == pytest.approx(s[-1] ** 2 / s[0])


@pytest.mark.parametrize("criterion", ["d", "o1", "o3", "o4", "i"])
def test_fast_exchange_trials_equal_direct_evaluation(pool, criterion):
    g, _ = ps.scaled_blocks(pool[1], NAMES, MASK)
    blocks = np.einsum("mri,mrj->mij", g, g)
    pool_mean = blocks.mean(0)
    rest = blocks[:12].sum(0)  # a regular 12-pose set (36 rows, 19 columns)
    ridge = ps.RIDGE * np.eye(19) if criterion in ("d", "o1", "i") else 0.0
    want = np.array([direct(rest + ridge + b, "d" if criterion == "o1" else criterion, pool_mean) for b in blocks])
    if criterion == "o1":
        want = np.exp(want / (2 * 19)) / math.sqrt(36)
    got = ps._trial_values(g, blocks, rest, criterion, 36, pool_mean)
    np.testing.assert_allclose(got, want, rtol=1e-8)
    if criterion in ("o3", "o4"):  # the pruning skips exactly the candidates that cannot beat the threshold
        threshold = float(np.median(want))
        pruned = ps._trial_values(g, blocks, rest, criterion, 36, pool_mean, threshold)
        kept = np.isfinite(pruned)
        np.testing.assert_allclose(pruned[kept], want[kept], rtol=1e-8)
        assert np.all(want[~kept] <= threshold) and kept.sum() < len(want)


@pytest.mark.parametrize("criterion", ps.CRITERIA)
def test_selection_beats_every_one_of_200_random_sets(pool, criterion):
    jac = pool[1]
    sel = ps.select_poses(jac, NAMES, MASK, 20, criterion=criterion)
    assert len(sel.indices) == len(set(sel.indices)) == 20 and list(sel.indices) == sorted(sel.indices)
    assert sel.value >= sel.greedy_value - 1e-12 and sel.set_rank == sel.rank == 19
    g, _ = ps.scaled_blocks(jac, NAMES, MASK)
    blocks = np.einsum("mri,mrj->mij", g, g)
    rng = np.random.default_rng(0)
    key = "d" if criterion == "o1" else criterion
    for _ in range(200):
        subset = rng.choice(len(jac), 20, replace=False)
        assert direct(blocks[subset].sum(0), key, blocks.mean(0)) < sel.indices_all[key]


def test_o1_and_d_choose_the_same_poses_and_selection_is_deterministic(pool):
    a = ps.select_poses(pool[1], NAMES, MASK, 15, criterion="d")
    b = ps.select_poses(pool[1], NAMES, MASK, 15, criterion="o1")
    assert a.indices == b.indices == ps.select_poses(pool[1], NAMES, MASK, 15, criterion="d").indices


def test_exchange_reaches_the_exhaustive_optimum_of_a_small_pool(pool):
    jac = pool[1][:13]
    sel = ps.select_poses(jac, NAMES, MASK, 7, criterion="d")
    g, _ = ps.scaled_blocks(jac, NAMES, MASK)
    blocks = np.einsum("mri,mrj->mij", g, g)
    best = max(itertools.combinations(range(13), 7), key=lambda s: direct(blocks[list(s)].sum(0), "d", None))
    assert sel.indices == best


# --- degenerate pools and requests ------------------------------------------------------------


def test_a_pool_of_equal_poses_reports_what_it_cannot_identify(paper):
    q = np.tile(np.radians([10.0, -80.0, 20.0, 30.0, 40.0, 50.0]), (50, 1))
    sel = ps.select_poses(robot_jacobian(paper, q), NAMES, MASK, 3, criterion="o3")
    doc = json.loads(json.dumps(sel.to_dict(), allow_nan=False))
    assert doc["pool_rank"] == 3 and len(doc["not_identifiable"]) == 21 and doc["n_selected"] == 3
    assert all(v is None or math.isfinite(v) for v in doc["criteria"].values())


def test_a_joint_that_never_moves_in_the_pool_lowers_the_rank(paper, pool):
    q = pool[0].copy()
    q[:, 1] = -1.2  # joint 2 frozen
    sel = ps.select_poses(robot_jacobian(paper, q), NAMES, MASK, 20, criterion="d")
    assert sel.rank < 19 and sel.set_rank == sel.rank and len(sel.not_identifiable) == 24 - sel.rank
    json.dumps(sel.to_dict(), allow_nan=False)


@pytest.mark.parametrize(
    "k, criterion, message",
    [(5, "d", "select at least 7"), (301, "d", "cannot select 301 poses from a pool of 300"), (0, "d", "cannot select 0"), (20, "x", "unknown criterion")],
)
def test_impossible_requests_are_input_errors(pool, k, criterion, message):
    with pytest.raises(InputError, match=message):
        ps.select_poses(pool[1], NAMES, MASK, k, criterion=criterion)


# --- the gain on held-out poses ----------------------------------------------------------------


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_d_optimal_sets_beat_random_sets_on_held_out_error_over_10_seeds(paper):
    # 20 poses chosen from 2000 candidates vs the pool's first 20 (a random set), sigma 0.01 mm, LM,
    # 500 noise-free held-out poses per seed
    doc = evaluate_poses(paper, make_error_table("table2", 6), select=20, pool_size=2000, criteria=["d"], seeds=range(10), noise_mm=0.01, validation_poses=500)
    s = doc["summary"]
    assert s["d"]["median_mm"] < 0.9 * s["random"]["median_mm"]
    assert s["d"]["expected_wins_over_random"] >= 9  # the expected error, free of each run's noise draw
    assert abs(s["random"]["median_mm"] / 0.012 - 1) < 0.2  # the random sets are docs/design.md's N = 20 case


@pytest.mark.slow
def test_every_criterion_beats_random_over_20_seeds(paper):
    doc = evaluate_poses(paper, make_error_table("table2", 6), select=20, pool_size=2000, criteria=list(ps.CRITERIA), seeds=range(20), noise_mm=0.01, validation_poses=500)
    for name in ps.CRITERIA:
        assert doc["summary"][name]["expected_median_mm"] < doc["summary"]["random"]["expected_median_mm"]
