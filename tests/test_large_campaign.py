"""Large campaigns: the R-factor analyses and the chunked Jacobian give what the direct paths give.

The reference is the same computation on the full 3N x P Jacobian in one pass (the path every
small dataset takes), switched on by raising the thresholds.
"""

import sys

import numpy as np
import pytest

from calsim.models.error_sets import make_error_table
from calsim.models.robot import load_robot
from calsim.optim import identifiability, problem as problem_module
from calsim.optim.identifiability import analyse, identifiable_error
from calsim.optim.problem import Problem
from calsim.optim.uncertainty import parameter_uncertainty
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

N_POSES = 1500  # 4,500 rows: above COMPRESS_ROWS


@pytest.fixture(scope="module")
def large():
    robot = load_robot("kr10-paper")
    data = simulate(robot, make_error_table("table2", 6), N_POSES, noise=IsotropicNoise(0.01), seed=4)
    return Problem.from_dataset(robot, data)


@pytest.fixture
def direct(monkeypatch):
    """Switch the large-campaign paths off: the full Jacobian, in one pass."""
    def switch():
        monkeypatch.setattr(identifiability, "COMPRESS_ROWS", sys.maxsize)
        monkeypatch.setattr(problem_module, "JACOBIAN_CHUNK", sys.maxsize)
    return switch


def test_a_large_campaign_takes_the_compressed_path(large):
    assert 3 * large.n_poses > identifiability.COMPRESS_ROWS and large.n_poses > problem_module.JACOBIAN_CHUNK / 2
    assert identifiability.compress_rows(large.nominal_jacobian).shape == (large.n_params, large.n_params)


def test_chunked_jacobian_is_the_one_pass_jacobian_bit_for_bit(large, monkeypatch, direct):
    x = np.random.default_rng(0).uniform(large.lower, large.upper)
    monkeypatch.setattr(problem_module, "JACOBIAN_CHUNK", 256)
    chunked = large.jacobian(x)
    direct()
    assert np.array_equal(chunked, large.jacobian(x))


def test_report_from_the_r_factor_matches_the_full_jacobian(large, direct):
    jac = large.nominal_jacobian
    fast = analyse(jac, large.names, large.length_mask)
    direct()
    slow = analyse(jac, large.names, large.length_mask)
    assert fast.rank == slow.rank == 19  # docs/design.md: kr10-paper, flange target
    assert (fast.identifiable, fast.dependent, fast.unobservable) == (slow.identifiable, slow.dependent, slow.unobservable)
    assert fast.combinations == slow.combinations
    assert fast.n_rows == slow.n_rows == 3 * N_POSES
    np.testing.assert_allclose(fast.singular_values, slow.singular_values, rtol=1e-10)
    np.testing.assert_allclose(fast.column_scale, slow.column_scale, rtol=1e-12)
    for key in fast.observability:
        assert fast.observability[key] == pytest.approx(slow.observability[key], rel=1e-10)


def test_identifiable_error_and_uncertainty_match_the_full_jacobian(large, direct):
    x = np.random.default_rng(1).uniform(large.lower, large.upper) * 0.1
    truth = make_error_table("table2", 6).reshape(-1)
    fast_err = identifiable_error(x, truth, large.nominal_jacobian, large.length_mask, names=large.names)
    fast_unc = parameter_uncertainty(large, x)
    direct()
    slow_err = identifiable_error(x, truth, large.nominal_jacobian, large.length_mask, names=large.names)
    slow_unc = parameter_uncertainty(large, x)
    for key in ("rms_length_mm", "max_length_mm", "rms_angle_rad", "max_angle_rad", "rms_position_mm"):
        assert fast_err[key] == pytest.approx(slow_err[key], rel=1e-9, abs=1e-15)
    assert fast_err["per_combination"].keys() == slow_err["per_combination"].keys()
    np.testing.assert_allclose(list(fast_err["per_combination"].values()), list(slow_err["per_combination"].values()), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(fast_unc.covariance, slow_unc.covariance, rtol=1e-8, atol=1e-20)


def test_nominal_jacobian_is_computed_once_and_read_only(large):
    assert large.nominal_jacobian is large.nominal_jacobian
    assert not large.nominal_jacobian.flags.writeable
    assert np.array_equal(large.nominal_jacobian, large.jacobian(np.zeros(large.n_params)))
