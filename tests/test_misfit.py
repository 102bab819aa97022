"""The misfit test (optim/misfit.py) and the gear-error world effect (sim/joint_effects.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from calsim.models.error_sets import make_world
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.optim.misfit import NoiseStatement, noise_statement, tracker_sigmas
from calsim.sim.campaign import simulate
from calsim.sim.joint_effects import GearError, JointEffects
from calsim.sim.noise import IsotropicNoise, TrackerNoise, sample_noise
from calsim.sim.outliers import GrossErrors
from calsim.sim.tracker import TrackerPlacement

ROBOT = load_robot("kr10-paper")
GEARS = JointEffects(gear_error=GearError.parse("2:0.05,3:0.05", 6))  # 0.05 mrad sin q on joints 2 and 3


def _fit(seed, effects=None, noise=IsotropicNoise(0.01), n=50, validation=None, **kw):
    world = make_world("table2", ROBOT, seed=0)
    data = simulate(world, n_poses=n, noise=noise, seed=seed, effects=effects, **kw)
    held = simulate(world, n_poses=validation, noise=noise, seed=seed + 1, effects=effects) if validation else None
    return calibrate(ROBOT, data, method="lm", validation=held)


def test_gear_error_is_the_documented_harmonic_sum():
    gear = GearError.parse("2:0.05:30:0.02:-45,5:1", 6)
    q = np.array([[0.1, 0.7, -1.2, 0.3, 2.0, -0.4]])
    hand = np.zeros(6)
    hand[1] = 1e-3 * (0.05 * np.sin(0.7 + np.radians(30)) + 0.02 * np.sin(1.4 - np.radians(45)))
    hand[4] = 1e-3 * np.sin(2.0)
    np.testing.assert_allclose(gear.offset_rad(q)[0], hand, rtol=0, atol=1e-15)
    for bad in ("7:0.1", "2", "2:x", "2:0.1,2:0.1", "2:1:2:3:4:5", "2:500"):
        with pytest.raises(InputError):
            GearError.parse(bad, 6)


def test_gear_error_world_is_measured_at_the_shifted_link_angles():
    world = make_world("table2", ROBOT, seed=0)
    data = simulate(world, n_poses=5, noise=IsotropicNoise(0.0), seed=3, effects=GEARS)
    link = data.q + GEARS.gear_error.offset_rad(data.q)  # recorded angles are the motor side
    np.testing.assert_allclose(data.points_mm, world.target_positions(link), atol=1e-9)  # MuJoCo against the world's own FK
    assert not np.allclose(data.points_mm, world.target_positions(data.q), atol=1e-3)
    assert data.meta["joint_effects"]["gear_error"]["amplitude_1x_mrad"] == [0.0, 0.05, 0.05, 0.0, 0.0, 0.0]


def test_sidecar_tracker_noise_matches_the_simulators_model():
    noise, placement = TrackerNoise(), TrackerPlacement()
    points = np.array([[900.0, 100.0, 800.0], [-300.0, 700.0, 1200.0], [1200.0, -500.0, 300.0]])
    radial, transverse, sight = tracker_sigmas(noise.describe(), placement.describe(), points)
    want_r, want_t = noise.sigmas(placement.to_tracker(points))
    np.testing.assert_allclose(radial, want_r, rtol=1e-12)
    np.testing.assert_allclose(transverse, want_t, rtol=1e-12)
    # whitening the simulator's own draws gives unit covariance (sim/noise.py's sampling, tracker frame)
    rng = np.random.default_rng(0)
    local = np.repeat(placement.to_tracker(points[:1]), 40000, axis=0)
    draws = sample_noise(noise, local, rng) @ placement.rotation.T  # to the base frame
    state = NoiseStatement("t", np.repeat(radial[:1], 40000), np.repeat(transverse[:1], 40000), np.repeat(sight[:1], 40000, axis=0))
    np.testing.assert_allclose(np.cov(state.whiten(draws).T), np.eye(3), atol=0.03)
    np.testing.assert_allclose(state.colour(state.whiten(draws)), draws, atol=1e-12)


def test_misfit_flags_a_gear_error_world_at_fifty_poses():
    cal = _fit(1, GEARS)
    m = cal.record.misfit
    assert m["tested"] and m["p_value"] < 0.01 and m["sigma_ratio"] > 1.2
    assert m["dof"] == 3 * 50 - cal.identifiability.rank and m["noise_source"] == "sidecar (isotropic)"
    assert m["warning"] and "does not explain the data" in m["warning"] and "--model" in m["warning"]
    # the conclusion is the one verdict line (optim/verdict.py), not a second warning beside it
    assert cal.record.verdict["kind"] == "misfit" and m["warning"] not in cal.warnings
    assert "does not explain the data" in cal.record.verdict["line"] and "--model" in cal.record.verdict["line"]


def test_misfit_stays_quiet_on_a_world_the_model_contains():
    for noise in (IsotropicNoise(0.01), TrackerNoise()):
        cal = _fit(1, noise=noise)
        m = cal.record.misfit
        assert m["tested"] and m["p_value"] > 0.01 and 0.8 < m["sigma_ratio"] < 1.2
        assert not any("does not explain" in w for w in cal.warnings)


def test_prediction_at_the_stated_sigma_scales_with_the_stated_over_estimated_sigma():
    cal = _fit(1, GEARS, validation=60)
    val = cal.record.validation
    hat, stated = val.predicted, val.predicted_at_stated_sigma
    ratio = cal.record.misfit["sigma_ratio"]
    assert stated.parameter_sigma.startswith("stated") and hat.parameter_sigma.startswith("sigma-hat")
    # isotropic noise, an LM fit: sigma-hat / sigma is the test's ratio, and the RMS prediction is linear in sigma
    sigma_hat = cal.record.uncertainty["sigma_mm"]
    assert sigma_hat / 0.01 == pytest.approx(ratio * np.sqrt(cal.record.misfit["dof"] / cal.uncertainty.dof), rel=1e-6)
    assert stated.truth.rms_mm == pytest.approx(hat.truth.rms_mm * 0.01 / sigma_hat, rel=1e-6)
    assert val.truth.mean_mm > 3 * stated.truth.mean_mm  # the misfit: held out far above the noise prediction


def test_no_stated_noise_or_noise_free_data_is_not_tested():
    cal = _fit(1, noise=IsotropicNoise(0.0))
    assert not cal.record.misfit["tested"] and "noise-free" in " ".join(cal.record.misfit["notes"])
    world = make_world("table2", ROBOT, seed=0)
    data = simulate(world, n_poses=30, noise=IsotropicNoise(0.01), seed=2)
    bare = type(data)(data.q_deg, data.points_mm, {})
    cal = calibrate(ROBOT, bare, method="lm")
    assert not cal.record.misfit["tested"] and "--noise-mm" in cal.record.misfit["notes"][0]
    stated = calibrate(ROBOT, bare, method="lm", noise_mm=0.01)
    assert stated.record.misfit["tested"] and stated.record.misfit["noise_source"] == "stated (--noise-mm)"
    assert stated.record.misfit["p_value"] > 0.01


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_a_stated_sigma_that_is_no_sigma_is_refused(bad):
    world = make_world("table2", ROBOT, seed=0)
    data = simulate(world, n_poses=30, noise=IsotropicNoise(0.01), seed=2)
    with pytest.raises(InputError, match="above 0"):
        calibrate(ROBOT, data, method="lm", noise_mm=bad)
    with pytest.raises(InputError, match="above 0"):
        noise_statement(data, bad)


def test_outliers_and_robust_fits_qualify_the_test():
    cal = _fit(4, outliers=GrossErrors(0.1))
    assert any("gross errors" in n for n in cal.record.misfit["notes"])
    world = make_world("table2", ROBOT, seed=0)
    data = simulate(world, n_poses=50, noise=IsotropicNoise(0.01), seed=4, outliers=GrossErrors(0.1))
    robust = calibrate(ROBOT, data, method="lm-robust")
    m = robust.record.misfit
    kept = 50 - len(robust.record.robust["discounted"])
    assert m["tested"] and m["dof"] == 3 * kept - robust.identifiability.rank and any("inliers" in n for n in m["notes"])


def test_cli_states_sigma_and_refuses_a_bad_one(tmp_path, cli):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 30, "--noise-mm", 0.01).code == 0
    for bad in ("0", "-1", "nan"):
        res = cli("calibrate", data, "--method", "lm", "--noise-mm", bad, "--out", tmp_path / "bad.json")
        assert res.code == 2 and res.err.startswith("calsim: error:") and "above 0" in res.err and "Traceback" not in res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.csv", "m.json"]
    out = tmp_path / "r.json"
    res = cli("calibrate", data, "--method", "lm", "--noise-mm", 0.003, "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert doc["misfit"]["noise_source"] == "stated (--noise-mm)" and doc["misfit"]["p_value"] < 0.01
    assert "does not explain the data" in res.err and "misfit test: residual" in res.out


@pytest.mark.slow
@pytest.mark.parametrize("noise", [IsotropicNoise(0.01), TrackerNoise()], ids=["isotropic", "tracker"])
def test_false_alarm_rate_is_the_nominal_level(noise):
    """200 worlds the dh model contains (table2, N = 50): p-values uniform, alarms at p < 0.01 about 1 %."""
    p = np.array([_fit(100 + k, noise=noise).record.misfit["p_value"] for k in range(200)])
    alarms = int(np.sum(p < 0.01))
    assert alarms <= 7  # Binomial(200, 0.01): P(>= 8) ~ 1e-3
    assert 0.43 < p.mean() < 0.57  # uniform: mean 0.5, sd of the mean 0.02
    assert 0.06 < np.mean(p < 0.1) < 0.15


def test_a_per_row_sigma_column_weights_the_test():
    """The named-column CSV's per-row sigma (``dataset.sigma_mm``, mm per axis): heteroscedastic noise tested row by row."""
    from dataclasses import dataclass

    from calsim.models.dataset import Dataset

    @dataclass(frozen=True)
    class WithSigma(Dataset):  # what a dataset read with a sigma column offers
        sigma_mm: np.ndarray | None = None

    world = make_world("table2", ROBOT, seed=0)
    clean = simulate(world, n_poses=60, noise=IsotropicNoise(0.0), seed=7)
    sigma = np.where(np.arange(60) % 2 == 0, 0.005, 0.05)  # two instruments, 10x apart
    noisy = clean.points_mm + sigma[:, None] * np.random.default_rng(3).standard_normal((60, 3))
    data = WithSigma(clean.q_deg, noisy, {}, sigma)
    m = calibrate(ROBOT, data, method="lm").record.misfit
    assert m["noise_source"] == "per-row sigma column" and m["p_value"] > 0.01 and 0.7 < m["sigma_ratio"] < 1.3
    flat = calibrate(ROBOT, data, method="lm", noise_mm=0.005).record.misfit  # the small sigma for every row: misfit
    assert flat["p_value"] < 1e-6
    with pytest.raises(InputError, match="sigma column"):
        calibrate(ROBOT, WithSigma(clean.q_deg, noisy, {}, np.where(sigma > 0.01, 0.0, sigma)), method="lm")
