"""Under a flagged misfit the predicted held-out ranges widen by sigma-hat / sigma (optim/uncertainty.py)."""

from __future__ import annotations

import numpy as np
import pytest

from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.optim.records import PredictedFigures, Prediction, Validation
from calsim.optim.uncertainty import widen_under_misfit, widened_range
from calsim.sim.campaign import simulate
from calsim.sim.joint_effects import GearError, JointEffects
from calsim.sim.noise import IsotropicNoise

ROBOT = load_robot("kr10-paper")


def _validation():
    truth = PredictedFigures(1.0, 1.1, 2.0, (0.9, 1.2))
    predicted = Prediction(2.0, 2.2, 4.0, (1.8, 2.3), noise_mm=0.5, noise_source="sigma estimated on the identification set", truth=truth)
    return Validation(3.0, 3.3, 6.0, n=10, predicted=predicted)


def _misfit(ratio, p):
    return {"tested": True, "sigma_ratio": ratio, "p_value": p, "threshold": 0.01}


def test_a_flagged_fit_stretches_each_half_of_the_range_by_the_ratio():
    wide = widen_under_misfit(_validation(), _misfit(4.0, 0.0))
    # by hand: 2.0 - 4 x 0.2 = 1.2, 2.0 + 4 x 0.3 = 3.2; truth 1.0 - 4 x 0.1 = 0.6, 1.0 + 4 x 0.2 = 1.8
    assert wide.predicted.mean_mm_5_95 == pytest.approx((1.2, 3.2), abs=1e-12)
    assert wide.predicted.truth.mean_mm_5_95 == pytest.approx((0.6, 1.8), abs=1e-12)
    assert wide.predicted.widened_by == 4.0 and wide.predicted.mean_mm == 2.0  # the predicted mean itself stays
    assert widened_range(2.0, (1.8, 2.3), 20.0) == pytest.approx((0.0, 8.0))  # an error is never below 0
    again = Validation.from_json(wide.to_json())
    assert again.predicted.widened_by == 4.0 and tuple(again.predicted.mean_mm_5_95) == pytest.approx((1.2, 3.2))


@pytest.mark.parametrize("misfit", [None, {"tested": False}, _misfit(1.05, 0.3), _misfit(0.8, 0.0)], ids=["none", "untested", "consistent", "below-1"])
def test_an_unflagged_fit_keeps_its_ranges(misfit):
    assert widen_under_misfit(_validation(), misfit) == _validation()


def _gear_fit(effects):
    world = make_world("table2", ROBOT, seed=0)
    data = simulate(world, n_poses=50, noise=IsotropicNoise(0.01), seed=4, effects=effects)
    held = simulate(world, n_poses=60, noise=IsotropicNoise(0.01), seed=5, effects=effects)
    return calibrate(ROBOT, data, method="lm", validation=held)


def test_a_calibration_under_misfit_records_the_widening_and_a_consistent_one_does_not(monkeypatch):
    import calsim.optim.calibration as calibration

    gears = JointEffects(gear_error=GearError.parse("2:0.05,3:0.05", 6))
    flagged = _gear_fit(gears).record
    assert flagged.misfit["p_value"] < 0.01 and flagged.misfit["sigma_ratio"] > 1.3
    predicted = flagged.validation.predicted
    assert predicted.widened_by == pytest.approx(flagged.misfit["sigma_ratio"])
    monkeypatch.setattr(calibration, "widen_under_misfit", lambda validation, misfit: validation)
    raw = _gear_fit(gears).record.validation.predicted  # the same fit, its ranges as the covariance gives them
    assert raw.widened_by is None and raw.mean_mm == predicted.mean_mm
    assert predicted.mean_mm_5_95 == pytest.approx(widened_range(raw.mean_mm, raw.mean_mm_5_95, predicted.widened_by), rel=1e-12)
    assert predicted.truth.mean_mm_5_95 == pytest.approx(widened_range(raw.truth.mean_mm, raw.truth.mean_mm_5_95, predicted.widened_by), rel=1e-12)
    monkeypatch.undo()
    consistent = _gear_fit(None).record
    assert consistent.misfit["p_value"] >= 0.01 and consistent.validation.predicted.widened_by is None
    assert np.isfinite(consistent.validation.predicted.mean_mm_5_95).all()
