"""+thermal and the per-row temperature: lengths scale by 1 + alpha (T - T0) (issue 28 item 6)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calsim.files.exceptions import InputError
from calsim.models.calibrated import arm_of_robot, arm_toml
from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset, write_dataset
from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot, parse_robot
from calsim.optim import problem as problem_module
from calsim.optim.calibration import calibrate
from calsim.optim.exported import arm_from_problem
from calsim.optim.problem import Problem
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise
from calsim.sim.thermal import ThermalDrift

ROBOT = load_robot("kr10-paper")
WORLD = make_world("table2", ROBOT, seed=0)
DRIFT = ThermalDrift(12.0, 18.0, 28.0)  # steel, a room warming by 10 K over the campaign


def _data(seed=1, n=60, noise=0.01, drift=DRIFT):
    return simulate(WORLD, n_poses=n, noise=IsotropicNoise(noise), seed=seed, thermal=drift)


def _true_x(alpha=DRIFT.alpha_ppm_per_k):
    return np.append(WORLD.dh_errors.reshape(-1), alpha)


def test_the_model_at_the_true_alpha_predicts_the_simulated_drift_exactly():
    """Model kinematics against the simulator's MuJoCo world and its drift (an independent path), no noise."""
    data = _data(noise=0.0)
    assert data.temperature_c[0] == 18.0 and data.temperature_c[-1] == 28.0
    problem = Problem.from_dataset(ROBOT, data, model="dh+thermal")
    assert problem.model.reference_c == pytest.approx(23.0)
    np.testing.assert_allclose(problem.predict(_true_x()), data.points_mm, atol=1e-6)
    assert np.abs(problem.predict(_true_x(0.0)) - data.points_mm).max() > 0.05  # the drift is visible


@pytest.mark.parametrize("estimate", [(), ("base", "tool")])
@pytest.mark.parametrize("name", ["dh+thermal", "joint-frames+harmonics+thermal"])
def test_the_analytic_jacobian_matches_central_differences(name, estimate):
    problem = Problem.from_dataset(ROBOT, _data(n=8), model=name, estimate=estimate)
    rng = np.random.default_rng(2)
    x = 0.1 * rng.uniform(problem.lower, problem.upper)
    analytic = problem.jacobian(x)
    numeric = np.empty_like(analytic)
    for k in range(problem.n_params):
        e = np.zeros(problem.n_params)
        e[k] = 1e-6
        numeric[:, k] = (problem.residuals(x + e) - problem.residuals(x - e)) / 2e-6
    # the tool block's column omits the thermal scale (1 + ~1e-4) of the flange rotation: a relative 1e-4
    np.testing.assert_allclose(analytic, numeric, atol=2e-4 * np.abs(analytic).max())


def test_a_chunked_jacobian_takes_each_chunks_temperatures(monkeypatch):
    problem = Problem.from_dataset(ROBOT, _data(n=25), model="dh+thermal")
    x = _true_x()
    whole = problem.jacobian(x)
    monkeypatch.setattr(problem_module, "JACOBIAN_CHUNK", 7)
    np.testing.assert_allclose(problem.jacobian(x), whole, atol=1e-12)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_on_a_simulated_drift_the_thermal_model_recovers_alpha_and_reaches_the_noise_floor(seed):
    data, held = _data(seed), _data(seed + 100)
    plain = calibrate(ROBOT, data, method="lm", model="dh", validation=held)
    thermal = calibrate(ROBOT, data, method="lm", model="dh+thermal", validation=held)
    assert plain.record.misfit["p_value"] < 0.01 < thermal.record.misfit["p_value"]
    alpha = thermal.record.uncertainty["parameters"]["alpha_ppm_per_k"]
    assert abs(alpha["estimate"] - DRIFT.alpha_ppm_per_k) < 4 * alpha["std"] and alpha["std"] < 0.1 * DRIFT.alpha_ppm_per_k
    floor = thermal.record.validation.predicted.mean_mm
    assert thermal.record.validation.mean_mm < 1.1 * floor < plain.record.validation.mean_mm


def test_a_held_out_set_keeps_the_identification_campaigns_reference_temperature():
    problem = Problem.from_dataset(ROBOT, _data(), model="dh+thermal")
    other = problem.for_dataset(_data(seed=5, drift=ThermalDrift(12.0, 30.0, 31.0)))
    assert other.model.reference_c == problem.model.reference_c == pytest.approx(23.0)
    np.testing.assert_allclose(other.model.temperature_c[[0, -1]], [30.0, 31.0])


def test_temperatures_survive_the_csv_and_another_column_name_is_read(tmp_path):
    data = _data(n=12)
    path = tmp_path / "m.csv"
    write_dataset(path, data)
    back = read_dataset(path, robot=ROBOT)
    np.testing.assert_array_equal(back.temperature_c, data.temperature_c)
    assert back.columns["temperature_c"] == "temperature_c" and "temperature_c" not in back.columns["ignored"]
    renamed = tmp_path / "r.csv"
    renamed.write_text(path.read_text().replace("temperature_c", "measurement_temperature"))
    again = read_dataset(renamed, robot=ROBOT, columns=Columns(temperature="measurement_temperature"))
    np.testing.assert_array_equal(again.temperature_c, data.temperature_c)
    assert read_dataset(renamed, robot=ROBOT).temperature_c is None  # not calsim's name, not asked for
    with pytest.raises(InputError, match="no column room_temp"):
        read_dataset(path, robot=ROBOT, columns=Columns(temperature="room_temp"))


def test_the_thermal_model_without_temperatures_is_refused_in_one_line():
    data = _data(n=10, drift=None)
    with pytest.raises(InputError) as err:
        Problem.from_dataset(ROBOT, data, model="dh+thermal")
    assert "--temperature-column" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("text", ["12:20", "a:b:c", "500:20:25", "12:20:400"])
def test_bad_thermal_drift_options_are_refused(text):
    with pytest.raises(InputError):
        ThermalDrift.parse(text)


def test_the_calibrated_arm_predicts_the_calibration_at_each_rows_temperature():
    data = _data(n=40)
    cal = calibrate(ROBOT, data, method="lm", model="dh+harmonics+thermal", estimate=("base",))
    arm = arm_from_problem(cal.problem, cal.x)
    assert arm.reference_temperature_c == pytest.approx(23.0) and arm.has_thermal
    np.testing.assert_allclose(arm.positions(data.q, data.temperature_c), cal.problem.predict(cal.x), atol=1e-8)
    again = arm_of_robot(parse_robot(arm_toml(arm), "calibrated.toml"))  # the robot file keeps alpha and T0
    np.testing.assert_allclose(again.positions(data.q, data.temperature_c), arm.positions(data.q, data.temperature_c), atol=1e-9)
    assert not np.allclose(arm.positions(data.q), arm.positions(data.q, data.temperature_c), atol=1e-3)  # default: at T0


def test_simulate_and_calibrate_on_the_command_line(cli, tmp_path):
    data, out = tmp_path / "m.csv", tmp_path / "r.json"
    assert cli("simulate", "--poses", 40, "--noise-mm", 0.01, "--thermal-drift", "12:18:28", "--out", data).code == 0
    res = cli("calibrate", data, "--model", "dh+thermal", "--quiet", "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert doc["model_description"]["thermal"]["reference_temperature_c"] == pytest.approx(23.0)
    assert doc["calibrated_arm"]["thermal_alpha_per_k"] == pytest.approx(12e-6, rel=0.1)
    bad = cli("calibrate", data, "--model", "dh+thermal", "--temperature-column", "nope", "--out", tmp_path / "b.json")
    assert bad.code == 2 and "nope" in bad.err and not (tmp_path / "b.json").exists()
