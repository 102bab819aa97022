"""Gross measurement errors on the virtual tracker, and the robust identifier that discounts them."""

import json

import numpy as np
import pytest

from calsim.models.dataset import dataset_texts
from calsim.models.error_sets import error_set_rng, make_error_table
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.sim.noise import IsotropicNoise
from calsim.sim.outliers import GrossErrors
from calsim.sim.campaign import simulate

ARM = load_robot("kr10-paper")
TABLE = make_error_table("table2", 6, rng=error_set_rng(0), length_mm=0.25, angle_rad=0.05)


def _campaign(seed=4, outliers=None, n=50):
    return simulate(ARM, TABLE, n, noise=IsotropicNoise(0.01), seed=seed, outliers=outliers)


def test_outliers_leave_the_clean_campaign_and_the_other_rows_untouched(tmp_path):
    clean, none, zero = _campaign(), _campaign(outliers=None), _campaign(outliers=GrossErrors(0.0))
    assert dataset_texts(tmp_path / "a.csv", clean) == dataset_texts(tmp_path / "a.csv", none) == dataset_texts(tmp_path / "a.csv", zero)
    dirty = _campaign(outliers=GrossErrors(0.1, (2.0, 5.0)))
    rows = dirty.meta["outliers"]["rows"]
    assert len(rows) == 5 and dirty.meta["outliers"]["fraction"] == 0.1
    shift = np.linalg.norm(dirty.points_mm - clean.points_mm, axis=1)
    assert np.all(shift[np.setdiff1d(np.arange(50), rows)] == 0.0)
    assert np.all((shift[rows] >= 2.0) & (shift[rows] <= 5.0))
    np.testing.assert_array_equal(dirty.q_deg, clean.q_deg)


@pytest.mark.parametrize("text, expected", [("0.05", (0.05, (2.0, 5.0))), ("0.2:3", (0.2, (3.0, 3.0))), ("0:1-4", (0.0, (1.0, 4.0)))])
def test_outlier_option_syntax(text, expected):
    g = GrossErrors.parse(text)
    assert (g.fraction, g.size_mm) == expected


def test_robust_fit_discounts_the_outliers_and_matches_the_clean_fit():
    validation = simulate(ARM, TABLE, 200, noise=IsotropicNoise(0.01), seed=99)
    dirty = _campaign(outliers=GrossErrors(0.06))
    clean = calibrate(ARM, _campaign(), method="lm", validation=validation)
    plain = calibrate(ARM, dirty, method="lm", validation=validation)
    robust = calibrate(ARM, dirty, method="lm-robust", validation=validation)
    assert robust.record.robust["discounted"] == dirty.meta["outliers"]["rows"]
    truth = lambda c: c.validation.truth.mean_mm  # noqa: E731
    assert truth(robust) < 1.3 * truth(clean) and truth(plain) > 5 * truth(clean)
    assert robust.record.uncertainty["sigma_mm"] < 0.02  # estimated on the inliers


def test_robust_fit_on_clean_data_is_the_least_squares_fit():
    data = _campaign()
    lm, robust = calibrate(ARM, data, method="lm"), calibrate(ARM, data, method="lm-robust")
    assert robust.record.robust["discounted"] == []
    np.testing.assert_allclose(robust.x, lm.x, atol=1e-8)


def test_cli_robust_reports_the_discounted_poses(cli, tmp_path):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 40, "--noise-mm", 0.01, "--outliers", "0.05:3").code == 0
    rows = json.loads(data.with_suffix(".json").read_text())["outliers"]["rows"]
    res = cli("calibrate", data, "--method", "lm", "--robust", "--out", tmp_path / "result.json")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["method"] == "lm-robust" and doc["robust"]["discounted"] == rows
    assert f"discounted {len(rows)} of 40 poses" in res.out


@pytest.mark.parametrize(
    "args, message",
    [
        (("simulate", "--outliers", "0.6"), "in [0, 0.5]"),
        (("simulate", "--outliers", "-0.1"), "in [0, 0.5]"),
        (("simulate", "--outliers", "0.1:x"), "FRACTION[:SIZE_MM]"),
        (("simulate", "--outliers", "0.1:5-2"), "positive length"),
        (("run", "--outliers", "0.51", "--method", "lm"), "in [0, 0.5]"),
        (("run", "--robust", "--method", "pso"), "--robust is available for lm"),
    ],
)
def test_bad_outlier_options_give_one_line_and_write_nothing(cli, tmp_path, args, message):
    target = tmp_path / ("m.csv" if args[0] == "simulate" else "run")
    res = cli(*args, "--out", target)
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []
