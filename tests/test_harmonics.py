"""+harmonics: the joint transmission-error modifier, and modifiers that compose (issue 28 item 5, issue 27 item 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calsim.files.exceptions import InputError
from calsim.models.calibrated import arm_of_robot, arm_toml
from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot, parse_robot
from calsim.optim.calibration import calibrate
from calsim.optim.exported import arm_from_problem
from calsim.optim.idmodels import ChainModel, GravityModel, build_model, get_model
from calsim.optim.idmodels.chain import GravityTerm
from calsim.optim.idmodels.harmonics import from_gear_error, offset_rad
from calsim.optim.model_selection import candidate_names
from calsim.sim.campaign import simulate
from calsim.sim.joint_effects import GearError, JointEffects
from calsim.sim.noise import IsotropicNoise

ROBOT = load_robot("kr10-paper")
WORLD = make_world("table2", ROBOT, seed=0)
GEAR = GearError.parse("2:0.05:30:0.02:60,3:0.05:-45:0.02:10,5:0.03", 6)
CHAINS = ["dh+harmonics", "dh+gravity+harmonics", "joint-frames+compliance+harmonics", "offsets+harmonics", "dh-hayati+gravity+harmonics"]


def _central_differences(model, x, q, step=1e-7):
    out = np.empty((len(q), 3, model.n_params))
    for k in range(model.n_params):
        e = np.zeros(model.n_params)
        e[k] = step
        out[:, :, k] = (model.positions(x + e, q) - model.positions(x - e, q)) / (2 * step)
    return out


@pytest.mark.parametrize("name", CHAINS)
def test_the_analytic_jacobian_matches_central_differences(name):
    rng = np.random.default_rng(3)
    model = build_model(name, ROBOT, payload_kg=5.0)
    q = rng.uniform(-2.5, 2.5, (6, 6))
    lower, upper = model.default_bounds()
    x = 0.2 * rng.uniform(lower, upper)
    analytic = model.jacobian(x, q)
    assert analytic.shape == (6, 3, model.n_params)
    np.testing.assert_allclose(analytic, _central_differences(model, x, q), atol=2e-5 * np.abs(analytic).max())


def test_harmonic_coefficients_of_a_gear_error_reproduce_the_simulators_offset():
    q = np.random.default_rng(0).uniform(-3, 3, (50, 6))
    np.testing.assert_allclose(offset_rad(from_gear_error(GEAR), q), GEAR.offset_rad(q), atol=1e-15)


def test_the_model_at_the_gear_coefficients_predicts_the_gear_world_exactly():
    """The model's kinematics against the simulator's MuJoCo world (an independent path) on noise-free data."""
    data = simulate(ROBOT, np.zeros((6, 4)), n_poses=15, noise=IsotropicNoise(0.0), seed=4, effects=JointEffects(gear_error=GEAR))
    model = build_model("dh+harmonics", ROBOT)
    x = np.concatenate([np.zeros(24), from_gear_error(GEAR).reshape(-1)])
    np.testing.assert_allclose(model.positions(x, data.q), data.points_mm, atol=1e-6)
    assert np.abs(model.positions(np.zeros(model.n_params), data.q) - data.points_mm).max() > 0.02  # the gear error is visible


def test_one_joint_term_in_a_chain_is_the_single_modifier():
    single = build_model("dh+gravity", ROBOT)
    assert isinstance(single, GravityModel)  # a lone +gravity keeps its own class
    chained = ChainModel(single.geometric, (GravityTerm(single),))
    rng = np.random.default_rng(1)
    q = rng.uniform(-2, 2, (8, 6))
    x = 0.1 * rng.uniform(*single.default_bounds())
    assert chained.names == single.names
    np.testing.assert_allclose(chained.positions(x, q), single.positions(x, q), atol=1e-10)
    np.testing.assert_allclose(chained.jacobian(x, q), single.jacobian(x, q), atol=1e-9)


def test_chains_parse_in_any_order_to_one_canonical_name():
    assert get_model("dh+harmonics+gravity").name == "dh+gravity+harmonics"
    assert get_model("JOINT-FRAMES+thermal+harmonics").name == "joint-frames+harmonics+thermal"
    model = build_model("dh+gravity+harmonics", ROBOT)
    assert model.n_params == 24 + 84 + 24 and model.names[-4:] == ("h6_sin1_rad", "h6_cos1_rad", "h6_sin2_rad", "h6_cos2_rad")
    assert model.units[-1] == "rad" and not model.length_mask[24:].any()


@pytest.mark.parametrize("bad", ["dh+harmonics+harmonics", "dh+compliance+gravity", "dh+gears", "dh+"])
def test_bad_chains_are_refused_in_one_line(bad):
    with pytest.raises(InputError) as err:
        get_model(bad)
    assert "\n" not in str(err.value) and "model" in str(err.value)


def test_exporters_refuse_what_a_modifier_cannot_express(cli, tmp_path):
    assert get_model("dh+harmonics").refusal("urdf") and get_model("dh+harmonics").refusal("mjcf")
    assert get_model("dh+compliance+harmonics").refusal("mjcf").startswith("URDF and MJCF cannot express the joint harmonic")
    assert get_model("dh+compliance").refusal("mjcf") is None and get_model("dh").refusal("urdf") is None
    res = cli("run", "--poses", 10, "--model", "dh+harmonics", "--method", "lm", "--export-urdf", tmp_path / "a.urdf", "--out", tmp_path / "run")
    assert res.code == 2 and "harmonic" in res.err and not (tmp_path / "run").exists()


def test_auto_considers_harmonics():
    names = candidate_names(ROBOT)
    assert "dh+harmonics" in names and "joint-frames+gravity+harmonics" in names


def _gear_data(seed, n=100, effects=JointEffects(gear_error=GEAR)):
    return simulate(WORLD, n_poses=n, noise=IsotropicNoise(0.01), seed=seed, effects=effects)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_on_a_gear_error_world_harmonics_reach_the_noise_floor_and_the_misfit_test_stops_firing(seed):
    data, held = _gear_data(seed), _gear_data(seed + 100)
    plain = calibrate(ROBOT, data, method="lm", model="dh", validation=held)
    rich = calibrate(ROBOT, data, method="lm", model="dh+harmonics", validation=held)
    assert plain.record.misfit["p_value"] < 0.01 < rich.record.misfit["p_value"]
    assert 0.8 < rich.record.misfit["sigma_ratio"] < 1.2
    floor = rich.record.validation.predicted.mean_mm  # the noise floor uncertainty.py predicts for this design
    assert rich.record.validation.mean_mm < 1.1 * floor < plain.record.validation.mean_mm
    # the identified coefficients against the simulated ones, within their stated uncertainty (J6's are
    # unobservable: the target lies on its axis; sin q2 is the loosest, ~20 urad, over J2's range)
    stated = rich.record.uncertainty["parameters"]
    true = from_gear_error(GEAR)
    z = [(stated[n]["estimate"] - true[j, k]) / stated[n]["std"] for j in range(5) for k, n in enumerate(rich.problem.names[24 + 4 * j : 28 + 4 * j])]
    assert len(z) == 20 and max(abs(v) for v in z) < 4.0
    assert all(n not in stated for n in rich.problem.names[-4:])


def test_the_calibrated_arm_and_its_toml_carry_the_harmonics():
    data = _gear_data(5, n=60)
    cal = calibrate(ROBOT, data, method="lm", model="dh+gravity+harmonics")
    arm = arm_from_problem(cal.problem, cal.x)
    assert arm.harmonics_rad.shape == (6, 4) and arm.has_harmonics and not arm.is_dh_table
    q = data.q[:10]
    np.testing.assert_allclose(arm.positions(q), cal.problem.predict(cal.x)[:10], atol=1e-9)
    again = arm_of_robot(parse_robot(arm_toml(arm), "calibrated.toml"))
    np.testing.assert_allclose(again.positions(q), arm.positions(q), atol=1e-9)
    doc = json.loads(json.dumps(arm.describe()))
    assert len(doc["harmonics_rad"]) == 6 and doc["model"] == "dh+gravity+harmonics"
