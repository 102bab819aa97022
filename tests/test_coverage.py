"""--model auto leaves free joint functions (+gravity, +harmonics) out where the poses do not cover the joints' ranges."""

import numpy as np
import pytest

from calsim.models.dataset import Dataset
from calsim.models.robot import load_robot
from calsim.optim.coverage import COVERAGE, is_data_driven, joint_coverage, left_out_reason

ROBOT = load_robot("kr10-paper")


def _poses(fraction: float, n: int = 40, seed: int = 0) -> Dataset:
    """n poses spread over ``fraction`` of every joint's range around its middle (deg in the file, as calsim writes)."""
    low, high = np.degrees(ROBOT.limits.T)
    mid, half = (low + high) / 2, (high - low) / 2 * fraction
    q = np.random.default_rng(seed).uniform(mid - half, mid + half, (n, ROBOT.n_joints))
    q[0], q[1] = mid - half, mid + half  # the span is exactly the fraction
    return Dataset(q, np.zeros((n, 3)), {})


def test_coverage_is_the_span_over_the_range_per_joint():
    np.testing.assert_allclose(joint_coverage(ROBOT, _poses(0.5)), 0.5, rtol=1e-12)
    np.testing.assert_allclose(joint_coverage(ROBOT, _poses(1.0)), 1.0, rtol=1e-12)


def test_the_free_joint_terms_are_left_out_only_below_the_coverage():
    assert left_out_reason(ROBOT, _poses(COVERAGE + 0.01)) is None
    reason = left_out_reason(ROBOT, _poses(COVERAGE - 0.01))
    assert reason.startswith("+gravity and +harmonics left out") and "joint 6 79 %" in reason
    assert [is_data_driven(n) for n in ("dh", "dh+compliance", "dh+gravity", "joint-frames+harmonics", "dh+gravity+harmonics")] == [
        False, False, True, True, True]


@pytest.mark.parametrize("fraction, expect_terms", [(0.5, False), (0.95, True)])
def test_model_auto_ranks_them_only_on_covering_poses(fraction, expect_terms):
    from calsim.models.error_sets import make_world
    from calsim.optim.model_selection import select
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    q = _poses(fraction, n=40, seed=3).q_deg
    data = simulate(make_world("table2", ROBOT, seed=0), q_deg=q, noise=IsotropicNoise(0.01), seed=1)
    chosen = select(ROBOT, data, folds=5, ridge=None)
    names = [r.model for r in chosen.rows]
    assert any(is_data_driven(n) for n in names) is expect_terms
    assert (chosen.left_out is None) is expect_terms and ("left_out" in chosen.to_dict()) is not expect_terms
