"""compensate reads the calibration of every model (result.json or calibrated.toml, old files too), solves
position-only targets from several starts, gives every row a status and never fails the file for one."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from calsim.files.exceptions import InputError
from calsim.models.calibrated import CalibratedArm, arm_toml
from calsim.models.calibration_files import read_calibration
from calsim.models.robot import load_robot
from calsim.optim.compensation import STATUSES, compensate_targets

DATA = Path(__file__).parent / "data"
OLD_RESULT = DATA / "result-before-schema" / "result.json"
KR_URDF = DATA / "kr10r1420.urdf"


def _reachable(arm: CalibratedArm, n: int, seed: int) -> np.ndarray:
    """(n, 3) mm: the calibrated arm's own positions at random joint angles inside the ranges."""
    lower, upper = arm.nominal.limits.T
    return arm.positions(np.random.default_rng(seed).uniform(lower, upper, (n, arm.n_joints)))


def _write_targets(path: Path, points: np.ndarray) -> None:
    path.write_text("x_mm,y_mm,z_mm\n" + "".join(",".join(repr(float(v)) for v in p) + "\n" for p in points))


def _read_commands(path: Path) -> tuple[np.ndarray, list[str]]:
    rows = [line.split(",") for line in path.read_text().splitlines()[1:]]
    return np.array([[float(v) for v in r[:-1]] for r in rows]), [r[-1] for r in rows]


def _compensated(cli, tmp_path, calibration: Path, points: np.ndarray, *extra):
    targets, out = tmp_path / "targets.csv", tmp_path / "commands.csv"
    _write_targets(targets, points)
    res = cli("compensate", targets, "--calibration", calibration, "--out", out, *extra)
    assert res.code == 0, res.err
    assert "Traceback" not in res.err
    return _read_commands(out)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A simulated KR10 campaign (realistic errors, 80 poses, 0.01 mm noise), made once."""
    from calsim.cli.main import main

    folder = tmp_path_factory.mktemp("campaign")
    try:
        main(["simulate", "--out", str(folder / "m.csv"), "--errors", "realistic", "--poses", "80", "--noise-mm", "0.01", "--seed", "3"])
    except SystemExit as exc:
        assert exc.code in (0, None)
    return folder / "m.csv"


MODEL_CASES = [
    ("dh", ()), ("dh", ("--estimate", "base,tool")), ("dh-hayati", ("--estimate", "base,tool")),
    ("joint-frames", ()), ("joint-frames", ("--estimate", "base,tool")), ("offsets", ("--estimate", "base,tool")),
    ("joint-frames+compliance", ("--estimate", "base,tool")), ("dh+gravity", ()),
]


@pytest.mark.slow
@pytest.mark.parametrize("model,estimate", MODEL_CASES, ids=[m + ("+frames" if e else "") for m, e in MODEL_CASES])
def test_compensate_takes_the_result_of_every_model_and_reaches_position_targets(cli, tmp_path, campaign, model, estimate):
    result = tmp_path / "result.json"
    res = cli("calibrate", campaign, "--model", model, "--method", "lm", *estimate, "--out", result, "--quiet")
    assert res.code == 0, res.err
    arm = read_calibration(result)
    assert arm.model == model
    points = _reachable(arm, 100, seed=len(model) + len(estimate))
    q_deg, status = _compensated(cli, tmp_path, result, points)
    assert set(status) <= set(STATUSES)
    ok = np.array([s == "ok" for s in status])
    assert ok.sum() >= 95, status
    q = arm.nominal.q_from_file(q_deg)
    np.testing.assert_allclose(arm.positions(q[ok]), points[ok], rtol=0, atol=1e-5)  # CSV reprs: the commands reach the targets
    lower, upper = arm.nominal.limits.T
    assert np.all(q >= lower - 1e-12) and np.all(q <= upper + 1e-12)
    # the calibrated.toml beside it is the same arm (a plain DH table names no nominal robot: give it)
    toml_arm = read_calibration(tmp_path / "calibrated.toml", "kr10-paper")
    np.testing.assert_allclose(toml_arm.positions(q), arm.positions(q), rtol=0, atol=1e-9)


def test_a_result_written_before_this_reader_still_reads_and_compensates(cli, tmp_path):
    doc = json.loads(OLD_RESULT.read_text())
    arm = read_calibration(OLD_RESULT)
    assert arm.nominal.name == doc["robot_name"] and arm.n_joints == 6
    np.testing.assert_allclose(arm.dh_errors, doc["calibrated_arm"]["dh_errors"], rtol=0, atol=0)
    # older still: no calibrated_arm, only the DH error table (read through the table)
    del doc["calibrated_arm"]
    table_only = tmp_path / "table.json"
    table_only.write_text(json.dumps(doc))
    from_table = read_calibration(table_only)
    np.testing.assert_allclose(from_table.dh_errors, doc["error_table"], rtol=0, atol=0)
    points = _reachable(from_table, 40, seed=1)
    _, status = _compensated(cli, tmp_path, table_only, points)
    assert status.count("ok") >= 38


def test_a_result_of_a_non_dh_model_without_its_arm_is_refused_in_one_line(tmp_path):
    doc = json.loads(OLD_RESULT.read_text())
    del doc["calibrated_arm"]
    doc["model"] = "joint-frames"
    path = tmp_path / "jf.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="without calibrated_arm.*calibrate again"):
        read_calibration(path)


@pytest.mark.parametrize("text,message", [
    ("{}", "not a calsim result"),
    ("[1, 2]", "not a calsim result"),
    ('{"calibrated_arm": 3, "robot": "kr10-paper"}', "calibrated_arm must be an object"),
    ('{"calibrated_arm": {"base": [1e308, 0, 0, 0, 0, 0]}, "robot": "kr10-paper"}', "finite and within"),
    ('{"calibrated_arm": {"format": 1, "robot_name": "kr10-paper"}, "robot": "kr10-paper"}', "incomplete or malformed"),
])
def test_wrong_result_files_are_refused_in_one_line(cli, tmp_path, text, message):
    path = tmp_path / "r.json"
    path.write_text(text)
    program = tmp_path / "p.csv"
    program.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n10,-80,80,20,30,40\n")
    res = cli("compensate", program, "--calibration", path, "--out", tmp_path / "c.csv")
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1, res.err
    assert not (tmp_path / "c.csv").exists()
    res = cli("export-mjcf", "--from", path, "--out", tmp_path / "a.xml")
    assert res.code == 2 and message in res.err and not (tmp_path / "a.xml").exists()


def _urdf_result(tmp_path) -> Path:
    """A result.json identified on the KR10 URDF's base_link -> tool0 chain (its calibrated_arm as calibrate writes it)."""
    shutil.copy(KR_URDF, tmp_path / "kr.urdf")
    ref = f"{tmp_path / 'kr.urdf'}#tip=tool0"
    robot = load_robot(ref).with_tool((0.0, 0.0, 50.0))
    rng = np.random.default_rng(5)
    arm = CalibratedArm(robot, rng.normal(0, 0.1, (6, 4)) * [1, 0.001, 0.001, 1], model="dh")
    doc = {"robot": ref, "robot_name": robot.name, "model": "dh", "tool_offset_mm": [0.0, 0.0, 50.0], "calibrated_arm": arm.describe()}
    (tmp_path / "r.json").write_text(json.dumps(doc))
    (tmp_path / "r.toml").write_text(arm_toml(arm))
    return tmp_path / "r.json"


def test_a_urdf_result_is_refused_for_another_tip_link_and_taken_for_its_own(cli, tmp_path):
    result = _urdf_result(tmp_path)
    program = tmp_path / "p.csv"
    program.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n10,-80,80,20,30,40\n")
    urdf = tmp_path / "kr.urdf"
    for calibration in (result, tmp_path / "r.toml"):
        res = cli("compensate", program, "--calibration", calibration, "--robot", urdf, "--tip-link", "link_6", "--out", tmp_path / "c.csv")
        assert res.code == 2 and len(res.err.strip().splitlines()) == 1, res.err
        assert ("tool0" in res.err or "another chain" in res.err) and not (tmp_path / "c.csv").exists()
        res = cli("compensate", program, "--calibration", calibration, "--robot", urdf, "--tip-link", "tool0", "--out", tmp_path / "c.csv")
        assert res.code == 0, res.err
        (tmp_path / "c.csv").unlink()
    res = cli("compensate", program, "--calibration", result, "--out", tmp_path / "c.csv")  # the recorded chain
    assert res.code == 0, res.err


def test_an_unreachable_row_gets_its_status_and_the_others_are_solved(cli, tmp_path):
    arm = read_calibration(_urdf_result(tmp_path))
    points = _reachable(arm, 20, seed=2)
    points = np.vstack([points[:10], [[9000.0, 0.0, 0.0]], [[0.0, 0.0, 5000.0]], points[10:]])  # beyond the arm's 1.4 m reach
    _, status = _compensated(cli, tmp_path, tmp_path / "r.json", points)
    assert status[10] in ("unreachable", "joint-limit") and status[11] in ("unreachable", "joint-limit")
    assert status[:10] + status[12:] == ["ok"] * 20


def test_position_targets_are_solved_deterministically_and_row_by_row():
    arm = read_calibration(OLD_RESULT)
    points = _reachable(arm, 30, seed=4)
    out, _ = compensate_targets(arm, points)
    again, _ = compensate_targets(arm, points)
    assert np.array_equal(out.q_rad, again.q_rad) and out.status == again.status
    part, _ = compensate_targets(arm, points[7:19])  # a row's answer does not depend on the other rows
    assert np.array_equal(part.q_rad, out.q_rad[7:19]) and part.status == out.status[7:19]
