"""Compensation reaches its targets on the calibrated arm; the ISO 9283 figures; the commands' bad input."""

import json

import numpy as np
import pytest

from calsim.models.calibrated import CalibratedArm
from calsim.models.robot import load_robot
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


@pytest.mark.slow
def test_compensated_accuracy_reaches_the_calibrations_predicted_error(cli, tmp_path):
    """The issue's target: realistic + kr10 compliance + 10 kg world, compensated AP within 1.2x the predicted held-out error."""
    out, rrd = tmp_path / "acc.json", tmp_path / "acc.rrd"
    res = cli("accuracy", "--out", out, "--rrd", rrd)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert doc["sets"]["nominal"]["AP_mean_mm"] > 0.4  # about 0.5 mm and more before calibration
    assert doc["compensated_AP_over_predicted"] <= 1.2
    assert rrd.stat().st_size > 0
