"""Compensation reaches its targets on the calibrated arm; the ISO 9283 figures; the commands' bad input."""

import json

import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.calibrated import CalibratedArm
from calsim.models.robot import load_robot, parse_robot
from calsim.models.transforms import placement, rotation_angles
from calsim.optim.compensation import compensate_program, compensate_targets, flange_poses, nominal_arm
from calsim.optim.studies.accuracy import iso_cube_points, iso_figures


def _arm():
    robot = load_robot("kr10-paper").with_tool((30.0, 20.0, 100.0))
    rng = np.random.default_rng(4)
    return CalibratedArm(robot, rng.normal(0, 0.2, (6, 4)) * [1, 0.002, 0.002, 1], rng.normal(0, 0.5, 6) * [1, 1, 1, 0.001, 0.001, 0.001],
                         rng.normal(0, 0.1, (6, 6)) * [1, 1, 1, 0.001, 0.001, 0.001])


def test_program_form_gives_the_nominal_flange_pose_on_the_calibrated_arm():
    arm = _arm()
    q = np.radians([[10, -80, 80, 20, 30, 40], [-30, -100, 110, -10, 50, 0]])
    out = compensate_program(arm, q)
    assert out.status == ("ok", "ok")
    want_p, want_r = flange_poses(nominal_arm(arm), q)
    got_p, got_r = flange_poses(arm, out.q_rad)
    np.testing.assert_allclose(got_p, want_p, atol=1e-6)
    np.testing.assert_allclose(got_r, want_r, atol=1e-9)
    assert np.abs(arm.positions(q) - want_p).max() > 0.5  # without compensation the arm misses
    assert not nominal_arm(arm).base.any()  # the arm's own base error is calibration, not nominal (no registration here)


def test_targets_are_reached_and_far_ones_get_a_status():
    arm = _arm()
    targets = np.array([[900.0, 100.0, 600.0], [1000.0, -200.0, 800.0], [9000.0, 0.0, 0.0]])
    out, first = compensate_targets(arm, targets)
    assert out.status[:2] == ("ok", "ok") and out.status[2] != "ok"
    np.testing.assert_allclose(arm.positions(out.q_rad[:2]), targets[:2], atol=1e-6)
    lower, upper = arm.nominal.limits.T
    assert np.all(out.q_rad >= lower) and np.all(out.q_rad <= upper)


TIAGO = "data/real/tiago-mocap/tiago_48_schunk.urdf"
SLIDER = """
name = "slider-scara"
[base]
placement = [100.0, 50.0, 400.0, 0.0, 0.0, 30.0]
[[joint]]
type = "prismatic"
a_mm = 0.0
alpha_deg = 0.0
d_mm = 100.0
theta_offset_deg = 0.0
min_mm = 0.0
max_mm = 300.0
[[joint]]
a_mm = 350.0
alpha_deg = 0.0
d_mm = 0.0
theta_offset_deg = 0.0
min_deg = -150.0
max_deg = 150.0
[[joint]]
a_mm = 300.0
alpha_deg = 0.0
d_mm = 0.0
theta_offset_deg = 0.0
min_deg = -150.0
max_deg = 150.0
[[joint]]
a_mm = 0.0
alpha_deg = 180.0
d_mm = 0.0
theta_offset_deg = 0.0
min_deg = -170.0
max_deg = 170.0
[tool]
offset_mm = [20.0, 0.0, 80.0]
"""


def _with_base_arm(robot, registration):
    """A calibrated arm of ``robot`` (nominal base B) whose registration R and own base error b_m compose
    as B E(b) = E(R) B E(b_m) (models/calibrated.py)."""
    j = robot.n_joints
    rng = np.random.default_rng(7)
    own = rng.normal(0, 0.3, 6) * [1, 1, 1, 0.001, 0.001, 0.001]
    inner = np.linalg.inv(robot.base) @ placement(registration) @ robot.base @ placement(own)
    base = np.concatenate([inner[:3, 3], rotation_angles(inner[:3, :3])])
    return CalibratedArm(robot, rng.normal(0, 0.1, (j, 4)) * [1, 0.001, 0.001, 1], base, rng.normal(0, 0.05, (j, 6)) * [1, 1, 1, 0.001, 0.001, 0.001],
                         registration=np.asarray(registration, float))


def _mid_poses(robot, n, seed):
    lower, upper = robot.limits.T
    return np.random.default_rng(seed).uniform(lower + 0.2 * (upper - lower), upper - 0.2 * (upper - lower), (n, robot.n_joints))


def test_a_prismatic_robot_with_a_base_is_compensated_with_its_slide_in_mm():
    robot = load_robot(TIAGO, tip_link="wrist_ft_tool_link").with_tool((20.0, -10.0, 80.0))
    registration = np.array([5.0, -3.0, 10.0, 0.01, -0.02, 0.03])
    arm = _with_base_arm(robot, registration)
    q = _mid_poses(robot, 4, 1)
    # the nominal arm is the robot's own kinematics (robot base frame) carried by the registration
    in_base = kinematics.positions(robot, np.zeros(robot.n_params), q)
    reg = placement(registration)
    np.testing.assert_allclose(nominal_arm(arm).positions(q), in_base @ reg[:3, :3].T + reg[:3, 3], rtol=0, atol=1e-9)
    out = compensate_program(arm, q)
    assert out.status == ("ok",) * 4
    want_p, want_r = flange_poses(nominal_arm(arm), q)
    got_p, got_r = flange_poses(arm, out.q_rad)
    np.testing.assert_allclose(got_p, want_p, atol=1e-6)
    np.testing.assert_allclose(got_r, want_r, atol=1e-9)
    assert np.all(out.q_rad[:, 0] >= 0.0) and np.all(out.q_rad[:, 0] <= 350.0)  # the torso's range, mm
    assert np.abs(out.q_rad[:, 0] - q[:, 0]).max() > 0.01  # the slide takes part (mm)
    targets, _ = compensate_targets(arm, want_p, q)
    assert targets.status == ("ok",) * 4
    np.testing.assert_allclose(arm.positions(targets.q_rad), want_p, atol=1e-6)


def test_an_arm_of_fewer_than_six_joints_is_compensated_in_position_only():
    robot = parse_robot(SLIDER, source="slider.toml")
    arm = _with_base_arm(robot, np.zeros(6))
    q = _mid_poses(robot, 5, 2)
    out = compensate_program(arm, q)
    assert out.status == ("ok",) * 5 and np.all(np.isnan(out.orientation_error_rad))
    want, _ = flange_poses(nominal_arm(arm), q)
    np.testing.assert_allclose(arm.positions(out.q_rad), want, atol=1e-6)
    assert np.abs(arm.positions(q) - want).max() > 0.1  # without compensation the arm misses


def test_compensate_command_speaks_mm_for_a_slide(cli, tmp_path):
    robot = load_robot(TIAGO, tip_link="wrist_ft_tool_link")
    arm = _with_base_arm(robot, np.zeros(6))
    result = tmp_path / "result.json"
    result.write_text(json.dumps({"robot": f"{TIAGO}#tip=wrist_ft_tool_link", "robot_name": robot.name,
                                  "error_table": arm.dh_errors.tolist(), "calibrated_arm": arm.describe()}))
    header = "q1_mm," + ",".join(f"q{i}_deg" for i in range(2, 9))
    program = tmp_path / "program.csv"
    program.write_text(f"{header}\n150,60,-20,-40,60,10,20,-30\n")
    out = tmp_path / "commands.csv"
    res = cli("compensate", program, "--calibration", result, "--out", out)
    assert res.code == 0, res.err
    lines = out.read_text().splitlines()
    assert lines[0] == header + ",status" and lines[1].endswith(",ok")
    got = np.array([float(v) for v in lines[1].split(",")[:-1]])
    q_nom = np.array([[150.0, *np.radians([60, -20, -40, 60, 10, 20, -30])]])
    np.testing.assert_allclose(arm.positions(robot.q_from_file(got[None])), nominal_arm(arm).positions(q_nom), atol=1e-6)
    for text, message in [("q1_deg," + header[6:] + "\n1,2,3,4,5,6,7,8\n", "joint columns must be q1_mm,q2_deg"),
                          (f"{header}\n400,60,-20,-40,60,10,20,-30\n", "outside the robot's ranges")]:
        program.write_text(text)
        res = cli("compensate", program, "--calibration", result, "--out", tmp_path / "x.csv")
        assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
        assert not (tmp_path / "x.csv").exists()


def test_iso_cube_points_and_figures_by_hand():
    p = iso_cube_points((0.0, 0.0, 0.0), 100.0)
    assert p[0].tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(np.linalg.norm(p[1] - [-50, -50, -50]), 0.1 * np.sqrt(3) * 100)  # 10 % of the diagonal
    attained = np.array([[1.0, 0, 0], [3.0, 0, 0]])
    fig = iso_figures(attained, np.zeros(3))
    assert fig["AP_mm"] == pytest.approx(2.0)
    assert fig["RP_mm"] == pytest.approx(1.0 + 3.0 * 0.0)  # both at distance 1 from the barycentre


def test_compensate_command_writes_commands_and_refuses_bad_input(cli, tmp_path):
    folder = tmp_path / "run"
    assert cli("run", "--out", folder, "--method", "lm", "--no-record", "--quiet", "--noise-mm", "0.01").code == 0
    targets = tmp_path / "targets.csv"
    targets.write_text("x_mm,y_mm,z_mm\n900,100,600\n9000,0,0\n")
    out = tmp_path / "commands.csv"
    res = cli("compensate", targets, "--calibration", folder / "result.json", "--out", out)
    assert res.code == 0, res.err
    lines = out.read_text().splitlines()
    assert lines[0] == "q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,status" and lines[1].endswith(",ok") and not lines[2].endswith(",ok")
    program = tmp_path / "program.csv"
    program.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n10,-80,80,20,30,40\n")
    assert cli("compensate", program, "--calibration", folder / "result.json", "--out", tmp_path / "p.csv").code == 0
    res = cli("compensate", program, "--calibration", folder / "calibrated.toml", "--out", tmp_path / "t.csv")
    assert res.code == 2 and "give --robot NOMINAL" in res.err  # a plain DH table names no nominal robot
    assert cli("compensate", program, "--calibration", folder / "calibrated.toml", "--robot", "kr10-paper", "--out", tmp_path / "t.csv").code == 0
    read = lambda p: np.array([[float(v) for v in line.split(",")[:-1]] for line in p.read_text().splitlines()[1:]])
    np.testing.assert_allclose(read(tmp_path / "t.csv"), read(tmp_path / "p.csv"), atol=1e-8)  # the robot file is the same arm
    bad = [("x_mm,y_mm,z_mm\n900,nan,600\n", "not a finite number"), ("q1_deg,q2_deg\n1,2\n", "2 joint columns")]
    for text, message in bad:
        targets.write_text(text)
        res = cli("compensate", targets, "--calibration", folder / "result.json", "--out", tmp_path / "x.csv")
        assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
        assert not (tmp_path / "x.csv").exists()
    res = cli("compensate", program, "--calibration", folder / "result.json", "--robot", "kr10r1420", "--out", tmp_path / "x.csv")
    assert res.code == 2 and "identified on robot" in res.err
    doc = json.loads((folder / "result.json").read_text())
    doc["calibrated_arm"]["format"] = 99
    (tmp_path / "old.json").write_text(json.dumps(doc))
    res = cli("compensate", program, "--calibration", tmp_path / "old.json", "--out", tmp_path / "x.csv")
    assert res.code == 2 and "format 99" in res.err and not (tmp_path / "x.csv").exists()


def test_accuracy_command_reports_iso_figures(cli, tmp_path):
    out = tmp_path / "acc.json"
    res = cli("accuracy", "--out", out, "--cycles", "3", "--poses", "30", "--payload-kg", "-1", "--model", "joint-frames")
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    sets = doc["sets"]
    assert sets["compensated"]["AP_mean_mm"] < 0.3 * sets["nominal"]["AP_mean_mm"]  # rigid realistic world: 0.15 -> 0.03 mm (3 cycles)
    assert len(sets["nominal"]["per_point"]) == 5 and "| compensated |" in res.out
    assert res.out.startswith("ISO 9283 pose accuracy (AP) and repeatability (RP), mm,")  # the table says what and in which unit
    assert res.out.strip().splitlines()[-1].endswith(f"wrote {out}")


@pytest.mark.slow
def test_compensated_accuracy_reaches_the_calibrations_predicted_error(cli, tmp_path):
    """The issue's target: realistic + kr10 compliance + 10 kg world, compensated AP within 1.2x the predicted held-out error."""
    out, rrd = tmp_path / "acc.json", tmp_path / "acc.rrd"
    res = cli("accuracy", "--out", out, "--rrd", rrd)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert doc["sets"]["nominal"]["AP_mean_mm"] > 0.4  # about 0.5 mm and more before calibration
    assert doc["compensated_AP_over_predicted"] <= 1.2
    assert rrd.stat().st_size > 0 and res.out.strip().endswith(f"wrote {out} and {rrd}")
