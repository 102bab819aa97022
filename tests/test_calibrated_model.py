"""The calibrated arm as files: robot TOML, URDF (read back by an independent parser) and MJCF."""

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.models.calibrated import calibrated_toml
from calsim.models.dataset import read_dataset
from calsim.models.robot import Joint, Robot, load_robot, parse_robot
from calsim.models.urdf import urdf_text
from calsim.optim.calibration import calibrate
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

OFF_AXIS = (30.0, 20.0, 100.0)


def _calibration(robot_name, method="lm", estimate=()):
    arm = load_robot(robot_name).with_tool(OFF_AXIS)
    truth = np.random.default_rng(7).uniform(-0.2, 0.2, (6, 4)) * np.array([1, 0.01, 0.01, 1])
    data = simulate(arm, truth, 30, noise=IsotropicNoise(0.01), seed=3)
    return arm, data, calibrate(arm, data, method=method, estimate=estimate)


def test_to_toml_writes_numpy_numbers_as_plain_floats():
    joint = Joint(np.float64(150.0), np.float64(-math.pi / 2), np.float64(450.0), np.float64(0.1), -3.0, 3.0)
    robot = Robot("np", (joint, joint), (np.float64(1.5), 0.0, 0.0))
    text = robot.to_toml()
    assert "np.float64" not in text
    again = parse_robot(text)
    assert again.joints[0].a_mm == 150.0 and again.tool_offset_mm == (1.5, 0.0, 0.0)
    assert again.joints[0].alpha_rad == pytest.approx(-math.pi / 2, abs=1e-15)


@pytest.mark.parametrize("robot_name, method, estimate", [("kr10-paper", "lm", ()), ("kr10r1420", "lm", ()), ("kr10r1420", "lm", ("tool",)), ("kr10-paper", "pso", ())])
def test_calibrated_toml_reproduces_the_calibrations_predictions(robot_name, method, estimate):
    arm, data, cal = _calibration(robot_name, method, estimate)
    doc = cal.record.to_json()
    tool = doc["frames"]["tool"]["offset_mm"] if estimate else None
    text = calibrated_toml(arm, doc["error_table"], not_identified=doc["not_identified"], tool_offset_mm=tool)
    robot = parse_robot(text)
    q = np.random.default_rng(1).uniform(arm.limits[:, 0], arm.limits[:, 1], (100, 6))
    expected = cal.predict(np.degrees(q))
    np.testing.assert_allclose(K.positions(robot, np.zeros(24), q), expected, rtol=0, atol=1e-9)
    assert all(name in text.splitlines()[2] for name in doc["not_identified"])
    assert np.abs(expected - K.positions(arm, np.zeros(24), q)).max() > 0.1  # the errors matter


def _axis_rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _urdf_rpy(rpy):
    r, p, y = rpy
    return _axis_rotation((0, 0, 1), y) @ _axis_rotation((0, 1, 0), p) @ _axis_rotation((1, 0, 0), r)


def _urdf_point(text, q, link="calsim_tcp"):
    """Base-frame origin of ``link`` (mm): a minimal URDF reader walking parent -> child joints."""
    root = ET.fromstring(text)
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    chain = []
    while link in by_child:
        chain.append(by_child[link])
        link = by_child[link].find("parent").get("link")
    rot, pos = np.eye(3), np.zeros(3)
    movable = 0
    for joint in reversed(chain):
        origin = joint.find("origin")
        xyz = np.array([float(v) for v in origin.get("xyz").split()])
        rpy = [float(v) for v in origin.get("rpy").split()]
        pos, rot = pos + rot @ xyz, rot @ _urdf_rpy(rpy)
        if joint.get("type") == "revolute":
            rot = rot @ _axis_rotation([float(v) for v in joint.find("axis").get("xyz").split()], q[movable])
            movable += 1
    return pos * 1000.0


@pytest.mark.parametrize("robot_name", ["kr10-paper", "kr10r1420"])
def test_urdf_of_the_calibrated_arm_reproduces_the_predictions(robot_name):
    arm, data, cal = _calibration(robot_name)
    text = urdf_text(arm, cal.record.error_table)
    q = np.random.default_rng(2).uniform(arm.limits[:, 0], arm.limits[:, 1], (40, 6))
    expected = cal.predict(np.degrees(q))
    got = np.array([_urdf_point(text, row) for row in q])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    limits = [(float(j.find("limit").get("lower")), float(j.find("limit").get("upper"))) for j in ET.fromstring(text).findall("joint") if j.get("type") == "revolute"]
    np.testing.assert_array_equal(limits, arm.limits)


def test_run_writes_a_calibrated_robot_that_calibrate_accepts(cli, tmp_path):
    folder = tmp_path / "run"
    res = cli("run", "--out", folder, "--method", "lm", "--no-record", "--quiet", "--noise-mm", "0.01",
              "--export-urdf", tmp_path / "arm.urdf", "--export-mjcf", tmp_path / "arm.xml")
    assert res.code == 0, res.err
    doc = json.loads((folder / "result.json").read_text())
    robot = load_robot(str(folder / "calibrated.toml"))
    assert robot.name == "kr10-paper-calibrated"
    np.testing.assert_allclose(robot.dh - load_robot("kr10-paper").dh, doc["calibrated_arm"]["dh_errors"], atol=1e-12)  # the minimum-norm solution
    held_out = read_dataset(folder / "validation.csv")
    before = np.linalg.norm(K.positions(load_robot("kr10-paper"), np.zeros(24), held_out.q) - held_out.points_mm, axis=1)
    after = np.linalg.norm(K.positions(robot, np.zeros(24), held_out.q) - held_out.points_mm, axis=1)
    assert after.mean() == pytest.approx(doc["validation"]["mean_mm"], abs=1e-9) and before.mean() > 1.0
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(tmp_path / "arm.xml"))
    assert model.njnt == 6
    assert ET.parse(tmp_path / "arm.urdf").getroot().get("name") == "kr10-paper-calibrated"
    # the calibrated file is a nominal robot like any other
    res = cli("calibrate", folder / "validation.csv", "--robot", folder / "calibrated.toml", "--method", "lm", "--out", tmp_path / "again.json", "--quiet")
    assert res.code == 0, res.err


def test_export_mjcf_from_a_result(cli, tmp_path):
    folder = tmp_path / "run"
    assert cli("run", "--out", folder, "--method", "lm", "--no-record", "--quiet").code == 0
    out = tmp_path / "cal.xml"
    res = cli("export-mjcf", "--from", folder / "result.json", "--out", out)
    assert res.code == 0, res.err
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(out))
    data = mujoco.MjData(model)
    doc = json.loads((folder / "result.json").read_text())
    robot = load_robot("kr10-paper")
    q = np.random.default_rng(3).uniform(robot.limits[:, 0], robot.limits[:, 1], (10, 6))
    expected = K.positions(robot, np.asarray(doc["error_table"]).reshape(-1), q)
    for row, point in zip(q, expected):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site("target").xpos * 1000.0, point, atol=0.01)  # the XML keeps ~6 digits


@pytest.mark.parametrize(
    "args, message",
    [
        (("--robot", "kr10r1420"), "identified on robot 'kr10-paper', not 'kr10r1420'"),
        (("--errors", "table2"), "not both"),
    ],
)
def test_export_mjcf_from_rejects_a_mismatch(cli, tmp_path, args, message):
    folder = tmp_path / "run"
    assert cli("run", "--out", folder, "--method", "lm", "--no-record", "--quiet").code == 0
    out = tmp_path / "cal.xml"
    res = cli("export-mjcf", "--from", folder / "result.json", "--out", out, *args)
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    assert not out.exists()


def test_calibrate_writes_the_calibrated_robot_beside_the_result_or_nothing(cli, tmp_path):
    from pathlib import Path

    data = Path(__file__).resolve().parent.parent / "data" / "table2-n20.csv"
    res = cli("calibrate", data, "--method", "lm", "--out", tmp_path / "fit.json", "--quiet")
    assert res.code == 0, res.err
    assert (tmp_path / "fit-calibrated.toml").is_file()
    res = cli("calibrate", data, "--method", "lm", "--out", tmp_path / "result.json", "--export-urdf", tmp_path / "fit.json" / "arm.urdf", "--quiet")
    assert res.code == 2 and "is a file" in res.err  # a folder that cannot be created (a missing one is)
    assert not (tmp_path / "result.json").exists() and not (tmp_path / "calibrated.toml").exists()
