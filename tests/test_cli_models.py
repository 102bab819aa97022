"""`--model` on calibrate / identifiability, `calsim models`, bad input; joint-frames on a DH world."""

import json
from pathlib import Path

import numpy as np
import pytest

from calsim.models.error_sets import make_error_table
from calsim.models.robot import load_robot
from calsim.optim.idmodels import MODELS
from calsim.optim.problem import Problem
from calsim.optim.registry import solve
from calsim.optim.uncertainty import parameter_uncertainty
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.mark.parametrize("model", ["dh-hayati", "joint-frames+compliance"])
def test_calibrate_with_a_model_records_it(cli, tmp_path, model):
    out = tmp_path / "r.json"
    res = cli("calibrate", DATA / "table2-n20-noise10um.csv", "--method", "lm", "--model", model, "--out", out, "--quiet", "--estimate", "tool")
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert doc["model"] == model and doc["model_description"]["name"] == model
    assert "error_table" not in doc  # a DH error table only for DH-table models
    assert set(doc["parameters"]) >= set(doc["model_description"]["names"]) | {"tool_x_mm"}
    assert doc["fitness_mm"] < 0.5  # 20 poses, sigma 0.01 mm: every model fits the DH world to the noise


def test_calibrate_default_model_is_dh(cli, tmp_path):
    out = tmp_path / "r.json"
    assert cli("calibrate", DATA / "table2-n20.csv", "--method", "lm", "--out", out, "--quiet").code == 0
    doc = json.loads(out.read_text())
    assert doc["model"] == "dh" and np.array(doc["error_table"]).shape == (6, 4)


def test_identifiability_per_model(cli):
    ranks = {}
    for model in ("dh", "dh-hayati", "joint-frames", "dh+compliance"):
        res = cli("identifiability", "--model", model, "--json")
        assert res.code == 0, res.err
        ranks[model] = json.loads(res.out)["rank"]
    assert ranks == {"dh": 19, "dh-hayati": 20, "joint-frames": 25, "dh+compliance": 23}


def test_models_lists_the_registry(cli):
    res = cli("models")
    assert res.code == 0
    for name in MODELS:
        assert name in res.out
    assert "+compliance" in res.out


def _robot_file(tmp_path, text):
    path = tmp_path / "arm.toml"
    path.write_text(text)
    return path


def _kr10_twisted(tmp_path):
    """kr10-paper with alpha2 = 90 deg: no two consecutive axes parallel."""
    text = load_robot("kr10-paper").to_toml()
    head, tail = text.split("alpha_deg = 0.0", 1)  # joint 2's
    return _robot_file(tmp_path, head + "alpha_deg = 90.0" + tail)


def _bare_kr10(tmp_path):
    text = load_robot("kr10-paper").to_toml()
    return _robot_file(tmp_path, "\n".join(line for line in text.splitlines() if not line.startswith("mass_kg")))


@pytest.mark.parametrize(
    "args, message",
    [
        (lambda t: ["--model", "dh+stiffness"], "unknown model"),
        (lambda t: ["--model", "dh+compliance", "--robot", _bare_kr10(t)], "has no masses"),
        (lambda t: ["--model", "dh-hayati", "--robot", _kr10_twisted(t)], "no nominally parallel"),
        (lambda t: ["--robot", _robot_file(t, "favourite = 1\n" + load_robot("kr10-paper").to_toml())], "unknown key"),
        (lambda t: ["--model", "dh+compliance", "--compliance-joints", "2,9"], "compliance joints"),
        (lambda t: ["--model", "joint-frames", "--bound-mm", "-1"], "--bound-mm"),
    ],
)
def test_bad_model_input_is_one_line_exit_2_and_writes_nothing(cli, tmp_path, args, message):
    out = tmp_path / "r.json"
    # the CSV alone: its sidecar names kr10-paper, and a --robot of another geometry (the twisted
    # arm) is refused against the sidecar before any model is built (cli/options.py, same_arm)
    data = tmp_path / "table2-n20.csv"
    data.write_bytes((DATA / "table2-n20.csv").read_bytes())
    res = cli("calibrate", data, "--out", out, "--quiet", "--method", "lm", *args(tmp_path))
    assert res.code == 2, res.err
    assert message in res.err and res.err.count("\n") == 1 and res.err.startswith("calsim: error:")
    assert not out.exists()


def test_identifiability_rejects_bad_models(cli, tmp_path):
    for args in (["--model", "nope"], ["--model", "joint-frames+compliance", "--robot", str(_bare_kr10(tmp_path))]):
        res = cli("identifiability", *args)
        assert res.code == 2 and res.err.startswith("calsim: error:") and res.err.count("\n") == 1


def test_joint_frames_reaches_its_floor_on_a_dh_world():
    """A DH-error world is exactly contained by joint-frames (DH_i(nominal + e) = E DH_i(nominal) E'):
    LM's held-out error against the true positions is at the model's predicted floor."""
    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    actual, floor = [], []
    for seed in range(6):
        ident = simulate(robot, table, 50, noise=IsotropicNoise(0.01), seed=seed)
        truth = simulate(robot, table, 200, noise=IsotropicNoise(0.0), seed=1000 + seed)
        problem = Problem.from_dataset(robot, ident, model="joint-frames")
        x = solve("lm", problem, rng=np.random.default_rng(0)).x
        held = problem.for_dataset(truth)
        actual.append(held.position_errors(x).mean())
        floor.append(parameter_uncertainty(problem, x, sigma_mm=0.01).predict(held.jacobian_at(held.poses.q, x))["mean_mm"])
    assert np.mean(actual) <= 1.1 * np.mean(floor)
    assert np.mean(floor) < 0.01  # mm: the floor itself is the noise-limited one, not a misfit


def test_calibrate_compliance_options_reach_the_model(cli, tmp_path):
    out = tmp_path / "r.json"
    args = ("--model", "dh+compliance", "--mass-scale", "0.8", "--payload-kg", "4", "--compliance-joints", "2,3,5")
    res = cli("calibrate", DATA / "table2-n20-noise10um.csv", "--method", "lm", "--out", out, "--quiet", *args)
    assert res.code == 0, res.err
    desc = json.loads(out.read_text())["model_description"]
    assert desc["names"][24:] == ["c2_urad_per_nm", "c3_urad_per_nm", "c5_urad_per_nm"]
    masses = desc["compliance"]["assumed_masses"]
    assert masses["payload_kg"] == 4.0 and masses["link_mass_kg"] == [0.8 * m for m in (40.0, 30.0, 25.0, 12.0, 4.0, 1.0)]


def test_any_model_is_validated_against_a_simulated_worlds_truth():
    """On a realistic world (docs/world.md) the sidecar's true world gives every model a truth block;
    joint-frames, which contains that world, ends near the noise, dh (base known) does not."""
    from calsim.models.error_sets import make_world
    from calsim.optim.calibration import calibrate

    robot = load_robot("kr10-paper")
    world = make_world("realistic", robot, seed=3)
    ident = simulate(world, n_poses=50, noise=IsotropicNoise(0.01), seed=3)
    held_out = simulate(world, n_poses=100, noise=IsotropicNoise(0.01), seed=4)
    truth = {}
    for model in ("dh", "joint-frames"):
        doc = calibrate(robot, ident, method="lm", validation=held_out, model=model).record.to_json()
        truth[model] = doc["validation"]["truth"]["mean_mm"]
        assert doc["validation"]["truth"]["mean_mm"] < doc["validation"]["mean_mm"]  # the held-out noise is left out
    assert truth["joint-frames"] < 0.02 and truth["dh"] > 3 * truth["joint-frames"]
