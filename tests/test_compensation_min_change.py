"""Program compensation holds what the calibration measured, with the least joint change in the stated metric
(optim/compensation.py ``min_change``, ``slide_mm_per_rad``; cli/compensate_cmd.py ``--hold``)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from calsim.cli.compensate_cmd import orientation_measured
from calsim.models.calibrated import CalibratedArm
from calsim.models.robot import load_robot, parse_robot
from calsim.optim.compensation import (
    Hold, compensate_program, flange_poses, joint_scale, min_change, nominal_arm, slide_mm_per_rad, solve,
)

from test_compensation import SLIDER, TIAGO, _mid_poses, _with_base_arm

KR_URDF = Path(__file__).parent / "data" / "kr10r1420.urdf"
TWO_SLIDES = """
name = "two-slides"
[[joint]]
type = "prismatic"
a_mm = 0.0
alpha_deg = 0.0
d_mm = 100.0
theta_offset_deg = 0.0
min_mm = 0.0
max_mm = 300.0
[[joint]]
type = "prismatic"
a_mm = 40.0
alpha_deg = 0.0
d_mm = 50.0
theta_offset_deg = 0.0
min_mm = 0.0
max_mm = 300.0
[tool]
offset_mm = [10.0, 0.0, 30.0]
"""


def _tiago_arm():
    robot = load_robot(TIAGO, tip_link="wrist_ft_tool_link").with_tool((20.0, -10.0, 80.0))
    return _with_base_arm(robot, np.array([5.0, -3.0, 10.0, 0.01, -0.02, 0.03]))


def test_two_parallel_slides_share_a_height_error_equally():
    robot = parse_robot(TWO_SLIDES, source="two-slides.toml")
    errors = np.zeros((2, 4))
    errors[0, 3] = 2.0  # the first slide's frame 2 mm higher than nominal
    arm = CalibratedArm(robot, errors)
    q = np.array([[100.0, 120.0], [20.0, 250.0]])
    assert slide_mm_per_rad(arm) == 1.0 and np.array_equal(joint_scale(arm), [1.0, 1.0])  # no revolute joint: mm as they are
    out = compensate_program(arm, q, hold=Hold.POSITION)
    assert out.status == ("ok", "ok")
    # by hand: any dq1 + dq2 = -2 mm holds the point; the least |dq| splits it, -1 mm each
    np.testing.assert_allclose(out.q_rad, q - 1.0, rtol=0, atol=1e-9)


def test_a_slide_on_its_range_end_stays_there_and_the_other_makes_up_for_it():
    robot = parse_robot(TWO_SLIDES, source="two-slides.toml")
    errors = np.zeros((2, 4))
    errors[0, 3] = -2.0  # 2 mm lower: the slides must rise 2 mm together, the first is at its 300 mm end
    out = compensate_program(CalibratedArm(robot, errors), np.array([[300.0, 120.0]]), hold=Hold.POSITION)
    assert out.status == ("ok",)
    np.testing.assert_allclose(out.q_rad, [[300.0, 122.0]], rtol=0, atol=1e-9)


def test_the_slide_metric_is_the_mean_lever_arm_of_the_revolute_joints():
    arm = _with_base_arm(parse_robot(SLIDER, source="slider.toml"), np.zeros(6))
    # home pose: the three revolute joints at 0 (all axes vertical), the arm stretched along x; the levers of the
    # point about the axes by hand: 350 + 300 + 20 (tool x), 300 + 20, 20 mm (the tool's 80 mm along the axis adds none)
    assert slide_mm_per_rad(arm) == pytest.approx((670.0 + 320.0 + 20.0) / 3, rel=1e-6)
    np.testing.assert_allclose(joint_scale(arm), [1.0 / slide_mm_per_rad(arm), 1.0, 1.0, 1.0])
    np.testing.assert_allclose(joint_scale(arm, 200.0), [1.0 / 200.0, 1.0, 1.0, 1.0])


@pytest.mark.parametrize("hold,ftol", [(Hold.POSITION, 1e-14), (Hold.POSE, 1e-10)])  # SLSQP's tightest settings that converge
def test_min_change_is_the_constrained_minimum_scipy_finds(hold, ftol):
    arm = _tiago_arm()
    q = _mid_poses(arm.nominal, 3, 5)
    s = joint_scale(arm)
    out = compensate_program(arm, q, hold=hold)
    assert out.status == ("ok",) * 3
    want_p, want_r = flange_poses(nominal_arm(arm), q)
    got_p, got_r = flange_poses(arm, out.q_rad)
    np.testing.assert_allclose(got_p, want_p, rtol=0, atol=1e-6)
    if hold is Hold.POSE:
        np.testing.assert_allclose(got_r, want_r, rtol=0, atol=1e-9)
    for row in range(3):  # independent reference: scipy's SLSQP on min |S (q - q_nom)|^2 subject to the held equations
        def held(x, row=row):
            p, r = flange_poses(arm, x[None])
            eq = [p[0] - want_p[row]]
            if hold is Hold.POSE:
                eq.append(1000.0 * Rotation.from_matrix(want_r[row].T @ r[0]).as_rotvec())
            return np.concatenate(eq)

        ref = minimize(lambda x, row=row: float(np.sum((s * (x - q[row])) ** 2)), q[row], method="SLSQP",
                       constraints=[{"type": "eq", "fun": held}], options={"ftol": ftol, "maxiter": 500})
        assert ref.success, ref.message
        np.testing.assert_allclose(s * (out.q_rad[row] - q[row]), s * (ref.x - q[row]), rtol=0, atol=1e-7)  # of changes ~1e-3
        assert np.sum((s * (out.q_rad[row] - q[row])) ** 2) <= ref.fun * (1 + 1e-6)


def test_min_change_moves_the_joints_less_than_the_damped_solve():
    arm = _tiago_arm()
    q = _mid_poses(arm.nominal, 6, 8)
    position, _ = flange_poses(nominal_arm(arm), q)
    s = joint_scale(arm)
    least = min_change(arm, position, q, None, s)
    damped = solve(arm, position, q)
    assert least.status == damped.status == ("ok",) * 6
    np.testing.assert_allclose(arm.positions(least.q_rad), position, rtol=0, atol=1e-6)
    assert np.all(np.linalg.norm(s * (least.q_rad - q), axis=1) <= np.linalg.norm(s * (damped.q_rad - q), axis=1) + 1e-12)
    assert np.any(np.linalg.norm(s * (least.q_rad - q), axis=1) < 0.9 * np.linalg.norm(s * (damped.q_rad - q), axis=1))


def test_program_compensation_is_deterministic_and_row_by_row():
    arm = _tiago_arm()
    q = _mid_poses(arm.nominal, 12, 3)
    out = compensate_program(arm, q, hold=Hold.POSITION)
    again = compensate_program(arm, q, hold=Hold.POSITION)
    assert np.array_equal(out.q_rad, again.q_rad) and out.status == again.status
    part = compensate_program(arm, q[4:9], hold=Hold.POSITION)
    assert np.array_equal(part.q_rad, out.q_rad[4:9]) and part.status == out.status[4:9]


def test_a_calibration_measured_orientation_only_from_full_poses_or_three_targets_off_a_line(tmp_path):
    def measured(doc, name="r.json"):
        path = tmp_path / name
        path.write_text(json.dumps({"calibrated_arm": {}, **doc}))
        return orientation_measured(path)

    assert not measured({"columns": {"points": [["x1", "y1", "z1"]]}})
    assert measured({"columns": {"points": [["x", "y", "z"]], "orientation": ["a", "b", "c"]}})
    plate = [[0.0, 0.0, 0.0], [50.0, 0.0, 0.0], [0.0, 40.0, 0.0]]
    assert measured({"frames": {"tool": {"offsets_mm": plate}}})
    assert not measured({"frames": {"tool": {"offsets_mm": plate[:2]}}})  # two targets: a line
    assert not measured({"frames": {"tool": {"offsets_mm": [[0.0, 0.0, 0.0], [50.0, 0.0, 0.0], [100.0, 0.5, 0.0]]}}})  # within 1 mm of a line
    (tmp_path / "c.toml").write_text("")
    assert not orientation_measured(tmp_path / "c.toml")  # a robot file records no measurement


def _slide_result(tmp_path, **extra) -> tuple[Path, CalibratedArm]:
    arm = _with_base_arm(load_robot(TIAGO, tip_link="wrist_ft_tool_link"), np.zeros(6))
    result = tmp_path / "result.json"
    result.write_text(json.dumps({"robot": f"{TIAGO}#tip=wrist_ft_tool_link", "robot_name": arm.nominal.name,
                                  "calibrated_arm": arm.describe(), **extra}))
    return result, arm


def _commands(path: Path) -> np.ndarray:
    return np.array([[float(v) for v in line.split(",")[:-1]] for line in path.read_text().splitlines()[1:]])


def test_compensate_holds_the_position_unless_the_calibration_measured_orientation(cli, tmp_path):
    header = "q1_mm," + ",".join(f"q{i}_deg" for i in range(2, 9))
    program = tmp_path / "program.csv"
    program.write_text(f"{header}\n150,60,-20,-40,60,10,20,-30\n200,30,10,-60,80,-20,40,10\n")
    result, arm = _slide_result(tmp_path)
    q_nom = arm.nominal.q_from_file(np.loadtxt(program, delimiter=",", skiprows=1))
    want_p, want_r = flange_poses(nominal_arm(arm), q_nom)
    runs = {}
    for hold in ("auto", "position", "pose"):
        out = tmp_path / f"{hold}.csv"
        res = cli("compensate", program, "--calibration", result, "--out", out, "--hold", hold)
        assert res.code == 0, res.err
        runs[hold] = arm.nominal.q_from_file(_commands(out))
        np.testing.assert_allclose(arm.positions(runs[hold]), want_p, rtol=0, atol=1e-6)
    assert "held: position (the calibration measured no orientation)" in cli("compensate", program, "--calibration", result, "--out", tmp_path / "a2.csv").out
    assert np.array_equal(runs["auto"], runs["position"])
    np.testing.assert_allclose(flange_poses(arm, runs["pose"])[1], want_r, rtol=0, atol=1e-9)
    assert np.abs(flange_poses(arm, runs["position"])[1] - want_r).max() > 1e-6  # position only: the orientation is free
    s = joint_scale(arm)
    assert np.all(np.linalg.norm(s * (runs["position"] - q_nom), axis=1) < np.linalg.norm(s * (runs["pose"] - q_nom), axis=1))
    (tmp_path / "full").mkdir()
    full_pose, _ = _slide_result(tmp_path / "full", columns={"orientation": ["rx", "ry", "rz"]})
    res = cli("compensate", program, "--calibration", full_pose, "--out", tmp_path / "f.csv")
    assert res.code == 0 and "held: pose (the calibration measured orientation)" in res.out
    assert np.array_equal(arm.nominal.q_from_file(_commands(tmp_path / "f.csv")), runs["pose"])
    res = cli("compensate", program, "--calibration", result, "--out", tmp_path / "x.csv", "--hold", "orientation")
    assert res.code == 2 and "--hold must be one of" in res.err and not (tmp_path / "x.csv").exists()


def test_a_relative_robot_path_is_found_beside_the_result_file(cli, tmp_path, monkeypatch):
    folder = tmp_path / "calibration"
    folder.mkdir()
    shutil.copy(KR_URDF, folder / "kr.urdf")
    robot = load_robot(f"{folder / 'kr.urdf'}#tip=tool0")
    arm = CalibratedArm(robot, np.random.default_rng(2).normal(0, 0.1, (6, 4)) * [1, 0.001, 0.001, 1])
    doc = {"robot": "kr.urdf#tip=tool0", "robot_name": robot.name, "calibrated_arm": arm.describe()}  # as calibrate, run in that folder, records it
    (folder / "result.json").write_text(json.dumps(doc))
    program = tmp_path / "p.csv"
    program.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n10,-80,80,20,30,40\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    res = cli("compensate", program, "--calibration", folder / "result.json", "--out", tmp_path / "c.csv")
    assert res.code == 0, res.err
    q = arm.nominal.q_from_file(_commands(tmp_path / "c.csv"))
    np.testing.assert_allclose(arm.positions(q), nominal_arm(arm).positions(np.radians([[10, -80, 80, 20, 30, 40]])), rtol=0, atol=1e-6)
    (folder / "kr.urdf").unlink()  # found in neither place: one line naming the file
    res = cli("compensate", program, "--calibration", folder / "result.json", "--out", tmp_path / "d.csv")
    assert res.code == 2 and "kr.urdf" in res.err and len(res.err.strip().splitlines()) == 1 and not (tmp_path / "d.csv").exists()
