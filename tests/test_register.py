"""``calsim register``: a calibration's arm kept, only the base and / or tool re-estimated (issue 28 item 4).

The simulated checks build the new session from the calibrated arm itself, moved by a rigid
motion chosen here (numpy, the record's own frames block for the old placement), so the
registration must find that motion and the new tool to solver precision, and leave every term of
the arm as it was, for every identification model of the registry.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calsim.models.calibration_files import read_calibration
from calsim.models.dataset import Dataset, read_dataset, write_dataset
from calsim.models.robot import load_robot
from calsim.models.world import World
from calsim.optim.calibration import calibrate
from calsim.optim.exported import exported_arm
from calsim.optim.idmodels import MODELS, MODIFIERS
from calsim.sim.thermal import ThermalDrift
from calsim.optim.registration import register
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

from audit_support import assert_clean_refusal

EVERY_MODEL = [*MODELS, *(f"{g}+{m}" for m in MODIFIERS for g in MODELS)]
TRACKER_MOVE_ROTVEC = np.array([0.3, -0.2, 2.5])  # rad: the tracker turned by about 145 deg
TRACKER_MOVE_MM = np.array([2500.0, -800.0, 300.0])
PROBE_MOVE_MM = np.array([1.5, -2.0, 3.0])  # the probe remounted: the point moves in the flange


@pytest.fixture(scope="module")
def robot():
    return load_robot("kr10-paper")


@pytest.fixture(scope="module")
def world(robot):
    rng = np.random.default_rng(1)
    return World(robot, rng.normal(0.0, [0.2, 0.002, 0.002, 0.2], (6, 4)), np.zeros(6), np.zeros((6, 6)))


@pytest.fixture(scope="module")
def first_session(world):
    return simulate(world, n_poses=40, noise=IsotropicNoise(0.01), seed=3)


@pytest.fixture(scope="module")
def new_poses_deg(world):
    return simulate(world, n_poses=60, noise=IsotropicNoise(0.0), seed=9).q_deg


def _calibrated(robot, dataset, model):
    """(calibration, its arm at x as identified) with base and tool estimated, as calsim calibrate would."""
    cal = calibrate(robot, dataset, method="lm", estimate=("base", "tool"), model=model)
    return cal, exported_arm(cal, minimum=False)[0]


def _moved_session(frames: dict, arm, q_deg, tool_shift=PROBE_MOVE_MM, rotvec=TRACKER_MOVE_ROTVEC, shift_mm=TRACKER_MOVE_MM):
    """(points (N, 3) mm of the new session, new tracker rotation, translation, new tool): the arm's flange points in the
    robot base frame (the old tracker placement undone with the record's ``frames`` block), the probe point moved by
    ``tool_shift``, then the new tracker placement applied."""
    q = arm.nominal.q_from_file(q_deg)
    tool = arm.nominal.tool + tool_shift
    flange = arm.frames(q)[:, -1]
    old = flange[:, :3, :3] @ tool + flange[:, :3, 3]
    base = frames["base"]
    r_old, t_old = np.asarray(base["rotation"]), np.asarray(base["translation_mm"])
    in_base = (old - t_old) @ r_old  # R^T (p - t), row-wise
    r_new = Rotation.from_rotvec(rotvec).as_matrix()
    return in_base @ r_new.T + shift_mm, r_new, shift_mm, tool


@pytest.mark.parametrize("model", EVERY_MODEL)
def test_register_after_a_tracker_move_recovers_the_new_frames_and_keeps_the_arm(robot, world, first_session, new_poses_deg, model):
    if "+thermal" in model:  # its first session carries each row's room temperature (the new one is read at T0)
        first_session = simulate(world, n_poses=40, noise=IsotropicNoise(0.01), seed=3, thermal=ThermalDrift(12.0, 20.0, 24.0))
    cal, arm = _calibrated(robot, first_session, model)
    points, r_new, t_new, tool = _moved_session(cal.record.frames, arm, new_poses_deg)
    fit = Dataset(new_poses_deg[:12], points[:12], {})
    reg = register(arm, fit)
    rec = reg.calibration.record
    assert rec.rms_mm < 1e-9
    base = rec.frames["base"]
    assert np.abs(np.asarray(base["rotation"]) - r_new).max() < 1e-12
    assert np.abs(np.asarray(base["translation_mm"]) - t_new).max() < 1e-8
    assert np.abs(reg.arm.nominal.tool - tool).max() < 1e-8
    new = reg.arm
    for term in ("dh_errors", "placements", "compliance_urad_per_nm", "gravity_terms_urad"):  # the arm as identified, bit for bit
        assert np.array_equal(getattr(new, term), getattr(arm, term)) if getattr(arm, term) is not None else getattr(new, term) is None, term
    assert (new.model, new.masses, new.not_determined) == (arm.model, arm.masses, arm.not_determined)
    q_rest = new.nominal.q_from_file(new_poses_deg[12:])
    assert np.abs(new.positions(q_rest) - points[12:]).max() < 1e-8  # poses the registration never saw
    assert np.allclose(new.gravity, r_new @ [0.0, 0.0, -1.0], rtol=0, atol=1e-12)  # gravity turns with the tracker


def test_estimate_tool_keeps_the_base_and_base_keeps_the_tool(robot, first_session, new_poses_deg):
    cal, arm = _calibrated(robot, first_session, "dh")
    q = arm.nominal.q_from_file(new_poses_deg)
    remounted = arm.frames(q)[:, -1] @ np.append(arm.nominal.tool + PROBE_MOVE_MM, 1.0)  # same tracker, probe moved
    reg = register(arm, Dataset(new_poses_deg[:8], remounted[:8, :3], {}), estimate=("tool",))
    assert np.abs(reg.arm.nominal.tool - (arm.nominal.tool + PROBE_MOVE_MM)).max() < 1e-8
    assert np.array_equal(reg.arm.base, arm.base) and np.array_equal(reg.arm.registration, arm.registration)
    points, r_new, t_new, _ = _moved_session(cal.record.frames, arm, new_poses_deg, tool_shift=np.zeros(3))
    moved = register(arm, Dataset(new_poses_deg[:8], points[:8], {}), estimate=("base",))
    assert np.array_equal(moved.arm.nominal.tool, arm.nominal.tool)
    assert np.abs(np.asarray(moved.calibration.record.frames["base"]["rotation"]) - r_new).max() < 1e-12
    assert np.abs(moved.arm.positions(q[8:]) - points[8:]).max() < 1e-8


# ---------------------------------------------------------------- the command


@pytest.fixture
def campaign(tmp_path, cli, robot, world, first_session, new_poses_deg):
    """A result.json of calsim calibrate (dh, base and tool) and a moved session's fit / held-out CSVs in tmp_path."""
    write_dataset(tmp_path / "first.csv", first_session)
    res = cli("calibrate", tmp_path / "first.csv", "--estimate", "base,tool", "--method", "lm", "--out", tmp_path / "result.json", "--quiet")
    assert res.code == 0, res.err
    arm = read_calibration(tmp_path / "result.json")
    points, *_ = _moved_session(json.loads((tmp_path / "result.json").read_text())["frames"], arm, new_poses_deg)
    write_dataset(tmp_path / "new.csv", Dataset(new_poses_deg[:10], points[:10], {"robot": "kr10-paper"}))
    write_dataset(tmp_path / "rest.csv", Dataset(new_poses_deg[10:], points[10:], {"robot": "kr10-paper"}))
    return tmp_path


def _outputs(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.name.startswith("reg")}


def test_register_command_writes_a_result_and_robot_with_the_new_frames(campaign, cli):
    out = campaign / "reg.json"
    res = cli("register", campaign / "new.csv", "--calibration", campaign / "result.json", "--validate", campaign / "rest.csv", "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert doc["validation"]["max_mm"] < 1e-8 and doc["n_poses"] == 10
    assert doc["registration"]["estimate"] == ["base", "tool"] and doc["model"] == "dh"
    assert set(doc["parameters"]) == {"base_x_mm", "base_y_mm", "base_z_mm", "base_rx_rad", "base_ry_rad", "base_rz_rad", "tool_x_mm", "tool_y_mm", "tool_z_mm"}
    first = json.loads((campaign / "result.json").read_text())["calibrated_arm"]
    assert doc["calibrated_arm"]["dh_errors"] == first["dh_errors"]
    held = read_dataset(campaign / "rest.csv", robot=load_robot("kr10-paper"))
    toml = read_calibration(campaign / "reg-calibrated.toml")
    assert np.abs(toml.positions(toml.nominal.q_from_file(held.q_deg)) - held.points_mm).max() < 1e-6
    again = cli("register", campaign / "new.csv", "--calibration", out, "--out", campaign / "reg2.json", "--quiet")  # a registration registers again
    assert again.code == 0, again.err


def test_same_inputs_same_registration_bit_for_bit(campaign, cli):
    docs = []
    for name in ("reg-a.json", "reg-b.json"):
        assert cli("register", campaign / "new.csv", "--calibration", campaign / "result.json", "--out", campaign / name, "--quiet").code == 0
        doc = json.loads((campaign / name).read_text())
        doc.pop("wall_s")
        docs.append(doc)
    assert docs[0] == docs[1]


def _write_json(path: Path, content) -> Path:
    path.write_text(json.dumps(content))
    return path


@pytest.mark.parametrize("case, expected", [
    ("another_robot", "was identified on robot 'kr10-paper', not 'kr10r1420'"),
    ("sidecar_of_another_robot", "was identified on robot 'kr10-paper', not 'kr10r1420'"),
    ("too_few_poses", "use at least 4 poses"),
    ("missing_column", "nope"),
    ("not_a_calibration", "not a calsim result"),
    ("no_frames", "--estimate must name base, tool or base,tool"),
])
def test_bad_input_refused_in_one_line_nothing_written(campaign, cli, case, expected):
    data, extra = campaign / "new.csv", []
    calibration = campaign / "result.json"
    if case == "another_robot":
        extra = ["--robot", "kr10r1420"]
        data = campaign / "plain.csv"
        body = (campaign / "new.csv").read_text()
        data.write_text(body)  # no sidecar: the robot is the option's
    elif case == "sidecar_of_another_robot":
        data = campaign / "other.csv"
        data.write_text((campaign / "new.csv").read_text())
        _write_json(campaign / "other.json", {"robot": "kr10r1420"})
    elif case == "too_few_poses":
        data = campaign / "three.csv"
        data.write_text("\n".join((campaign / "new.csv").read_text().splitlines()[:4]) + "\n")
    elif case == "missing_column":
        extra = ["--point-columns", "nope,y_mm,z_mm"]
    elif case == "not_a_calibration":
        calibration = _write_json(campaign / "compare.json", {"schema_version": 1, "methods": []})
    elif case == "no_frames":
        extra = ["--estimate", "none"]
    res = cli("register", data, "--calibration", calibration, "--out", campaign / "reg.json", *extra)
    assert_clean_refusal(res, expected)
    assert _outputs(campaign) == set()


def test_register_of_a_mujoco_campaign_after_a_tracker_move_predicts_the_moved_points(robot, world, new_poses_deg):
    """Noise-free sessions measured on the MuJoCo model of a DH world: a dh calibration of the first, registered on 10 poses
    of the second seen from a moved tracker, predicts that session's other poses as well as the calibration predicts them
    unmoved (a few 1e-6 mm: the dh model's dependencies judged at the nominal geometry, optim/local.py), within a factor 2."""
    first = simulate(world, n_poses=40, noise=IsotropicNoise(0.0), seed=3)
    cal = calibrate(robot, first, method="lm", estimate=("base", "tool"), model="dh")
    arm, _ = exported_arm(cal)
    second = simulate(world, q_deg=new_poses_deg, noise=IsotropicNoise(0.0), seed=9)
    r_new = Rotation.from_rotvec(TRACKER_MOVE_ROTVEC).as_matrix()
    moved = second.points_mm @ r_new.T + TRACKER_MOVE_MM
    reg = register(arm, Dataset(second.q_deg[:10], moved[:10], {}))
    q_rest = robot.q_from_file(second.q_deg[10:])
    own = np.abs(arm.positions(q_rest) - second.points_mm[10:]).max()  # the calibration against MuJoCo, tracker unmoved
    assert own < 1e-5
    assert np.abs(reg.arm.positions(q_rest) - moved[10:]).max() < 2 * own
    assert np.array_equal(reg.arm.dh_errors, arm.dh_errors)
