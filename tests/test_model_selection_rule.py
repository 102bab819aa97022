"""--model auto's rule: the simplest model within one standard error of the lowest CV score (optim/model_selection.py)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

from calsim.optim.model_selection import Row, one_standard_error_choice, rms_standard_error

import numpy as np


def _row(model, identifiable, cv, se):
    return Row(model, identifiable, identifiable, 0.0, float(identifiable), cv, cv * 0.8, None, None, cv_se_mm=se)


def test_standard_error_of_the_rms_by_hand():
    # two poses of one point each, squared errors 1 and 3 mm^2: MSE 2, its standard error
    # sqrt(var / P) = sqrt(2 / 2) = 1, the RMS's 1 / (2 sqrt 2)
    assert rms_standard_error(np.array([1.0, 3.0]), 2) == pytest.approx(1 / (2 * math.sqrt(2)), rel=1e-12)
    # two targets per pose: the pose is the unit, its two points' squares summed
    assert rms_standard_error(np.array([2.0, 6.0]), 4) == pytest.approx(1 / (2 * math.sqrt(2)), rel=1e-12)
    assert rms_standard_error(np.array([4.0, 4.0, 4.0]), 3) == 0.0  # every pose alike: no spread
    assert rms_standard_error(np.array([4.0]), 1) == math.inf  # one pose says nothing of the spread


def test_a_richer_model_within_one_standard_error_loses_to_the_simpler():
    simple, rich = _row("dh", 19, 0.0110, 0.0004), _row("joint-frames", 25, 0.0100, 0.0012)
    lowest, chosen = one_standard_error_choice([simple, rich])
    assert lowest is rich and chosen is simple  # 0.0110 <= 0.0100 + 0.0012
    tight = _row("joint-frames", 25, 0.0100, 0.0005)
    lowest, chosen = one_standard_error_choice([simple, tight])
    assert lowest is tight and chosen is tight  # 0.0110 > 0.0105: the richer model earns its parameters


def test_the_fewest_parameters_win_among_several_within_reach():
    rows = [_row("dh", 19, 0.0104, 0.001), _row("offsets", 5, 0.0108, 0.001), _row("joint-frames", 25, 0.0100, 0.001),
            _row("offsets+gravity", 33, 0.0101, 0.001)]
    assert one_standard_error_choice(rows)[1].model == "offsets"


def _study():
    path = Path(__file__).resolve().parents[1] / "docs" / "scripts" / "model_auto_study.py"
    spec = importlib.util.spec_from_file_location("model_auto_study", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow  # the small version of docs/scripts/model_auto_study.py: two worlds, every model fitted (~20 s)
def test_the_study_chooses_within_one_standard_error_and_never_richer_than_the_lowest():
    from calsim.models.robot import load_robot
    from calsim.optim.model_selection import select

    study, robot = _study(), load_robot("kr10-paper")
    for k in (1, 2):  # a realistic world, and one with compliance
        kind, ident, held = study.world_case(robot, k, 15)
        selection = select(robot, ident)
        rows = {r.model: r for r in selection.rows}
        lowest, chosen = rows[selection.lowest], rows[selection.winner]
        assert lowest.cv_rms_mm == min(r.cv_rms_mm for r in selection.rows if r.cv_rms_mm is not None)
        assert chosen.cv_rms_mm <= lowest.cv_rms_mm + lowest.cv_se_mm and chosen.identifiable <= lowest.identifiable
        errors = study.held_out_errors(robot, ident, held, selection)
        assert set(errors) == {r.model for r in selection.rows if r.cv_rms_mm is not None} and min(errors.values()) > 0
