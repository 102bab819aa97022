"""`calsim run --model`: the run identifies with the named model; the recording draws the actual arm
of a world that is not DH-only from the simulated world's own frames (models/world.py)."""

import json

import numpy as np
import pytest

from calsim.cli.calibrate_cmd import execute_run
from calsim.models.dataset import read_dataset
from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM, make_world
from calsim.models.robot import load_robot
from test_recording import read_back, verify

REALISTIC = ("--errors", "realistic", "--method", "lm", "--noise-mm", "0.01", "--poses", "50")


@pytest.fixture(scope="module")
def joint_frames_run(tmp_path_factory):
    """``calsim run --errors realistic --model joint-frames --method lm --noise-mm 0.01 --poses 50``."""
    folder = tmp_path_factory.mktemp("jf") / "r"
    doc = execute_run(folder, errors="realistic", method="lm", noise_mm=0.01, poses=50, model="joint-frames", quiet=True, echo=False)
    return folder, doc


def test_run_with_joint_frames_reaches_its_floor_on_a_realistic_world(cli, joint_frames_run, tmp_path):
    folder, doc = joint_frames_run
    assert doc["model"] == "joint-frames" and "error_table" not in doc
    truth = doc["validation"]["truth"]["mean_mm"]
    floor = doc["validation"]["predicted"]["truth"]["mean_mm"]  # the noise-limited error the model's uncertainty predicts
    assert truth < 0.012 and truth < 1.2 * floor
    # the same run with the default model (dh) cannot express the world's placement errors
    res = cli("run", *REALISTIC, "--no-record", "--quiet", "--out", tmp_path / "dh")
    assert res.code == 0, res.err
    assert json.loads((tmp_path / "dh" / "result.json").read_text())["validation"]["truth"]["mean_mm"] > 5 * truth


def test_run_writes_the_robot_file_of_a_joint_frames_model(joint_frames_run):
    folder, _ = joint_frames_run
    assert sorted(p.name for p in folder.iterdir()) == ["calibrated.toml", "measurements.csv", "measurements.json", "result.json", "run.rrd", "validation.csv", "validation.json"]
    assert "frame_placements" in (folder / "calibrated.toml").read_text()  # what a DH table cannot hold


def test_run_with_dh_hayati_on_the_default_case(cli, tmp_path):
    out = tmp_path / "hy"
    res = cli("run", "--model", "dh-hayati", "--out", out)
    assert res.code == 0, res.err
    doc = json.loads((out / "result.json").read_text())
    assert doc["model"] == "dh-hayati" and doc["method"] == "pso-aco" and (out / "calibrated.toml").exists()
    assert doc["validation"]["truth"]["mean_mm"] < 0.05 * 22.0  # the nominal arm is off by ~22 mm on the held-out poses
    closing = res.out.strip().splitlines()[-2]
    assert "calibrated.toml" in closing
    assert "model dh-hayati" in res.out.splitlines()[0]


def test_run_with_a_compliance_model_takes_its_options(tmp_path):
    doc = execute_run(tmp_path / "c", method="lm", noise_mm=0.01, poses=30, model="dh+compliance", payload_kg=4.0, mass_scale=0.8,
                      compliance_joints="2,3", record=False, quiet=True, echo=False)
    desc = doc["model_description"]
    assert desc["names"][24:] == ["c2_urad_per_nm", "c3_urad_per_nm"]
    assert desc["compliance"]["assumed_masses"]["payload_kg"] == 4.0
    assert (tmp_path / "c" / "calibrated.toml").is_file()  # dh+compliance is a DH table: the robot file is written


def _strips(entities, entity):
    """(N, J+2, 3) the arm's line strip at each pose, in pose order."""
    rows = sorted((pose, strips) for static, cols in entities[entity] if not static for pose, strips in zip(cols["pose"], cols["LineStrips3D:strips"]))
    assert [pose for pose, _ in rows] == list(range(len(rows)))
    return np.array([strips[0] for _, strips in rows])


def test_recording_draws_the_actual_arm_of_a_realistic_world(joint_frames_run, tmp_path):
    folder, _ = joint_frames_run
    data = read_dataset(folder / "measurements.csv")
    assert "true_error_table" not in data.meta  # no DH-only table: the actual arm comes from the world
    robot = load_robot("kr10-paper")
    world = make_world("realistic", robot, seed=0, length_mm=SEED_LENGTH_MM, angle_rad=SEED_ANGLE_RAD)  # run's default error seed
    assert not world.is_dh_only
    assert data.true_world(robot).describe() == world.describe()
    strips = _strips(read_back(folder / "run.rrd"), "world/robot/actual/links")
    assert strips.shape == (50, 8, 3)
    # rerun stores positions as float32 (a step of 6e-5 mm at 1 m): the drawn points are the world's
    # float64 positions rounded to float32, to 1e-6 mm, and within half a float32 step of them
    target, origins = world.target_positions(data.q), world.frames(data.q)[:, :, :3, 3]
    np.testing.assert_allclose(strips[:, -1], target.astype(np.float32), rtol=0, atol=1e-6)  # mm
    np.testing.assert_allclose(strips[:, :-1], origins.astype(np.float32), rtol=0, atol=1e-6)
    assert np.all(np.abs(strips[:, -1] - target) <= np.spacing(np.abs(target).astype(np.float32)) / 2)
    # the measured points are the world's targets plus 0.01 mm noise: the drawn arm ends among them
    assert np.abs(strips[:, -1] - data.points_mm).max() < 0.1
    verify(folder / "run.rrd", tmp_path)
