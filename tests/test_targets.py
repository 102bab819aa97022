"""Several targets per pose: kinematics with per-row targets, the wide CSV, simulate, calibrate, studies."""

import csv
import json

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.models.dataset import read_dataset, write_dataset
from calsim.models.error_sets import error_set_rng, make_error_table
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.optim.problem import Problem
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate
from calsim.sim.tracker import VirtualTracker

ARM = load_robot("kr10-paper")
TABLE = make_error_table("table2", 6, rng=error_set_rng(0), length_mm=0.25, angle_rad=0.05)
TRIANGLE = np.array([[0.0, 0.0, 50.0], [100.0, 0.0, 50.0], [50.0, 50.0 * 3**0.5, 50.0]])  # 100 mm sides
TRIANGLE_TEXT = "0,0,50;100,0,50;50,86.60254037844386,50"


def test_per_row_targets_equal_one_call_per_target(rng):
    robot = load_robot("kr10r1420").with_tool((5.0, -3.0, 20.0))
    errors = rng.uniform(-0.05, 0.05, 24)
    q = rng.uniform(-3, 3, (8, 6))
    rows_q, rows_t = np.repeat(q, 3, axis=0), np.tile(TRIANGLE, (8, 1))
    poses = K.prepare_poses(robot, rows_q, rows_t)
    expected = np.stack([K.positions(robot.with_tool(t), errors, q) for t in TRIANGLE], axis=1).reshape(-1, 3)
    np.testing.assert_allclose(K.positions(robot, errors, poses), expected, atol=1e-9)
    measured = expected + rng.normal(0, 0.1, expected.shape)
    assert K.distance_sum(robot, errors, poses, measured) == pytest.approx(np.linalg.norm(expected - measured, axis=1).sum(), rel=1e-12)
    jac = np.stack([K.jacobian(robot.with_tool(t), errors, q) for t in TRIANGLE], axis=1).reshape(-1, 3, 24)
    np.testing.assert_allclose(K.jacobian(robot, errors, poses), jac, atol=1e-9)


def test_per_row_jacobian_matches_finite_differences(rng):
    poses = K.prepare_poses(ARM, np.repeat(rng.uniform(-2, 2, (4, 6)), 3, axis=0), np.tile(TRIANGLE, (4, 1)))
    x = rng.uniform(-0.01, 0.01, 24)
    jac = K.jacobian(ARM, x, poses)
    h = 1e-6
    for k in (0, 5, 11, 22):
        step = np.zeros(24)
        step[k] = h
        fd = (K.positions(ARM, x + step, poses) - K.positions(ARM, x - step, poses)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], fd, atol=1e-5)


def test_simulated_targets_are_mujocos_sites_and_the_csv_is_wide(tmp_path):
    ds = simulate(ARM, TABLE, 6, noise=IsotropicNoise(0.0), seed=2, targets_mm=TRIANGLE)
    assert (ds.n, ds.n_poses, ds.n_targets) == (18, 6, 3)
    for k, t in enumerate(TRIANGLE):
        truth = VirtualTracker(ARM.with_tool(t), TABLE).true_positions(np.radians(ds.q_deg[k::3]))
        np.testing.assert_allclose(ds.points_mm[k::3], truth, atol=1e-6)
    path = tmp_path / "m.csv"
    write_dataset(path, ds)
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][6:] == ["x1_mm", "y1_mm", "z1_mm", "x2_mm", "y2_mm", "z2_mm", "x3_mm", "y3_mm", "z3_mm"] and len(rows) == 7
    back = read_dataset(path)
    np.testing.assert_array_equal(back.points_mm, ds.points_mm)
    np.testing.assert_array_equal(back.q_deg, ds.q_deg)
    np.testing.assert_array_equal(back.targets_mm, np.tile(TRIANGLE, (6, 1)))


def test_three_targets_identify_more_and_calibrate_to_the_truth():
    one = simulate(ARM, TABLE, 10, noise=IsotropicNoise(0.0), seed=1)
    three = simulate(ARM, TABLE, 10, noise=IsotropicNoise(0.0), seed=1, targets_mm=TRIANGLE)
    held_out = simulate(ARM, TABLE, 50, noise=IsotropicNoise(0.0), seed=9, targets_mm=TRIANGLE)
    c1, c3 = calibrate(ARM, one, method="lm"), calibrate(ARM, three, method="lm", validation=held_out)
    assert c1.identifiability.rank == 19 and c3.identifiability.rank == 23  # only dd2 + dd3 stays tied (J2 || J3)
    assert c3.record.not_identified == ("dd3",)
    assert c3.validation.mean_mm < 1e-6
    # the problem's rows are (pose, target) pairs, each at its own offset
    problem = Problem.from_dataset(ARM, three)
    np.testing.assert_allclose(problem.predict(TABLE.reshape(-1)), three.points_mm, atol=1e-6)


def test_cli_simulate_targets_calibrate_and_identifiability(cli, tmp_path):
    data, val = tmp_path / "m.csv", tmp_path / "v.csv"
    assert cli("simulate", "--out", data, "--poses", 12, "--noise-mm", 0.01, "--targets", TRIANGLE_TEXT).code == 0
    assert cli("simulate", "--out", val, "--poses", 30, "--seed", 1, "--noise-mm", 0.01, "--targets", TRIANGLE_TEXT).code == 0
    assert json.loads(data.with_suffix(".json").read_text())["tool_offsets_mm"] == TRIANGLE.tolist()
    res = cli("calibrate", data, "--validate", val, "--method", "lm", "--out", tmp_path / "result.json", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["identifiability"]["rank"] == 23 and doc["validation"]["n"] == 90 and doc["validation"]["truth"]["mean_mm"] < 0.02
    assert "rank 23 of 24" in cli("identifiability", "--from", data).out
    assert "rank 23 of 24" in cli("identifiability", "--poses", 12, "--targets", TRIANGLE_TEXT).out


def _sidecar_variant(tmp_path, change):
    src = tmp_path / "src.csv"
    write_dataset(src, simulate(ARM, TABLE, 10, noise=IsotropicNoise(0.0), seed=1, targets_mm=TRIANGLE))
    meta = json.loads(src.with_suffix(".json").read_text())
    change(meta)
    src.with_suffix(".json").write_text(json.dumps(meta))
    return src


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda m: m.update(tool_offsets_mm=m["tool_offsets_mm"][:2]), "has 3 target(s) per pose (9 position columns), its sidecar gives 2 tool_offsets_mm"),
        (lambda m: m.pop("tool_offsets_mm"), "its sidecar gives no tool_offsets_mm"),
        (lambda m: m.update(tool_offsets_mm=[[1, 2]] * 3), "tool_offsets_mm must be a list of [x, y, z] offsets"),
    ],
)
def test_target_offsets_that_disagree_with_the_columns_are_one_line(cli, tmp_path, change, message):
    src = _sidecar_variant(tmp_path, change)
    out = tmp_path / "result.json"
    res = cli("calibrate", src, "--method", "lm", "--out", out, "--quiet")
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    assert not out.exists() and not (tmp_path / "calibrated.toml").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (("simulate", "--targets", "1,2,3"), "at least two"),
        (("simulate", "--targets", "1,2,3;4,5"), "each --targets entry must be 3"),
        (("simulate", "--targets", "1,2,3;4,5,6", "--tool-offset", "1,1,1"), "not both"),
    ],
)
def test_bad_targets_options_are_one_line(cli, tmp_path, args, message):
    res = cli(*args, "--out", tmp_path / "m.csv")
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_tool_offset_refuses_several_targets(cli, tmp_path):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 12, "--targets", TRIANGLE_TEXT).code == 0
    res = cli("calibrate", data, "--tool-offset", "1,2,3", "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 2 and "drop --tool-offset" in res.err
    assert not (tmp_path / "r.json").exists()


def test_a_study_cell_with_three_targets(tmp_path, cli):
    spec = tmp_path / "s.toml"
    spec.write_text(f'repeats = 1\nvalidation_poses = 20\n[grid]\ntool_offsets_mm = ["{TRIANGLE_TEXT}"]\nnoise = [0.0]\nposes = [10]\nmethods = ["lm"]\n')
    res = cli("study", "--file", spec, "--out", tmp_path / "study", "--quiet", "--workers", 1)
    assert res.code == 0, res.err
    from calsim.optim.studies.results import read_results

    (row,) = read_results(tmp_path / "study")
    assert row.val_mean_mm < 1e-6
