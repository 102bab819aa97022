"""`calsim poses`, `poses-evaluate`, `frames-evaluate` end to end, and the joint-angle CSV format."""

import json

import numpy as np
import pytest

import calsim.cli.evaluate_cmd  # noqa: F401  (registers the commands on the app)
import calsim.cli.poses_cmd  # noqa: F401
from calsim.models.pose_files import read_poses, write_poses
from calsim.sim.campaign import candidate_pool
from calsim.models.dataset import read_dataset
from calsim.models.error_sets import make_error_table
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate


def test_poses_writes_a_subset_of_the_pool_with_its_report(cli, tmp_path):
    out = tmp_path / "p.csv"
    res = cli("poses", "--select", 12, "--from", 300, "--criterion", "o3", "--seed", 1, "--out", out)
    assert res.code == 0, res.err
    assert out.read_text().splitlines()[0] == "q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg"
    chosen = read_poses(out, 6)
    pool = candidate_pool(load_robot("kr10-paper"), 300, 1)
    assert chosen.shape == (12, 6) and all(any(np.array_equal(row, p) for p in pool) for row in chosen)
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["selection"]["criterion"] == "o3" and report["pool"]["n"] == 300
    assert report["selection"]["criteria"]["o3"] > report["first_k_of_pool"]["o3"]
    assert "rank 19 of the pool's 19" in res.out


def test_the_pool_starts_with_the_poses_simulate_measures_for_the_same_seed():
    arm = load_robot("kr10-paper")
    data = simulate(arm, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=4)
    assert np.array_equal(candidate_pool(arm, 200, 4)[:20], data.q_deg)


def test_measure_writes_a_dataset_that_calibrate_reads(cli, tmp_path):
    out, meas = tmp_path / "p.csv", tmp_path / "m.csv"
    res = cli("poses", "--select", 20, "--from", 400, "--out", out, "--measure", meas, "--noise-mm", 0.01, "--seed", 2)
    assert res.code == 0, res.err
    data = read_dataset(meas)
    assert np.array_equal(data.q_deg, read_poses(out)) and data.meta["noise"]["sigma_mm"] == 0.01
    result = tmp_path / "r.json"
    res = cli("calibrate", meas, "--method", "lm", "--out", result, "--quiet")
    assert res.code == 0, res.err
    doc = json.loads(result.read_text())
    assert doc["uncertainty"]["rank"] == 19 and doc["uncertainty"]["sigma_mm"] == pytest.approx(0.01, rel=0.3)


def test_pool_from_a_file_of_equal_poses_reports_what_it_cannot_identify(cli, tmp_path):
    pool = tmp_path / "pool.csv"
    write_poses(pool, np.tile([10.0, -80.0, 20.0, 30.0, 40.0, 50.0], (30, 1)))
    res = cli("poses", "--select", 2, "--pool", pool, "--out", tmp_path / "p.csv")
    assert res.code == 0, res.err
    assert "rank 3 of the pool's 3" in res.out and "not identifiable from this pool: " in res.out


def test_estimate_base_and_tool_selects_for_the_extended_model(cli, tmp_path):
    out = tmp_path / "p.csv"
    res = cli("poses", "--select", 30, "--from", 300, "--estimate", "base,tool", "--tool-offset", "30,20,100", "--out", out)
    assert res.code == 0, res.err
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["selection"]["pool_rank"] == 26 and "base_rz_rad" in report["selection"]["not_identifiable"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--select", "5", "--from", "100"], "select at least 7"),
        (["--criterion", "e"], "unknown criterion"),
        (["--from", "100", "--pool", "x.csv"], "not both"),
        (["--pool", "missing.csv"], "no such pose file"),
        (["--estimate", "wrist"], "cannot estimate wrist"),
        (["--from", "0"], "at least 1"),
        (["--from", "50", "--measure", "OUT"], "different files"),
        (["--from", "50", "--measure", "m.csv", "--errors", "nope"], "unknown error set"),
    ],
)
def test_bad_input_gives_one_line_exit_2_and_no_files(cli, tmp_path, args, message):
    out = tmp_path / "p.csv"
    args = [str(out) if a == "OUT" else (str(tmp_path / a) if a.endswith(".csv") else a) for a in args]
    res = cli("poses", "--out", out, *args)
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "text, message",
    [("q1_deg,q3_deg\n1,2\n", "header"), ("q1_deg,q2_deg\n1,x\n", "not a number"), ("q1_deg,q2_deg\n1,nan\n", "finite"), ("q1_deg,q2_deg\n", "no data rows"), ("q1_deg,q2_deg\n1\n", "fields")],
)
def test_pose_files_reject_bad_content(tmp_path, text, message):
    path = tmp_path / "p.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        read_poses(path)


def test_pose_files_round_trip_exactly_and_accept_measurement_csvs(tmp_path, rng):
    q = rng.uniform(-180, 180, (7, 6))
    write_poses(tmp_path / "p.csv", q)
    assert np.array_equal(read_poses(tmp_path / "p.csv", 6), q)
    (tmp_path / "m.csv").write_text("q1_deg,q2_deg,x_mm,y_mm,z_mm\n1.5,2,3,4,5\n")
    assert np.array_equal(read_poses(tmp_path / "m.csv"), [[1.5, 2.0]])


def test_poses_evaluate_writes_per_seed_and_summary_figures(cli, tmp_path):
    out = tmp_path / "e.json"
    res = cli("poses-evaluate", "--seeds", 2, "--from", 200, "--select", 10, "--criteria", "d,i", "--validation-poses", 50, "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert [r["seed"] for r in doc["runs"]] == [0, 1] and set(doc["summary"]) == {"random", "d", "i"}
    assert doc["summary"]["d"]["median_mm"] > 0 and "beats random" in res.out


def test_frames_evaluate_recovers_the_misplaced_tracker(cli, tmp_path):
    out = tmp_path / "f.json"
    res = cli("frames-evaluate", "--seeds", 2, "--poses", 40, "--validation-poses", 60, "--out", out)
    assert res.code == 0, res.err
    s = json.loads(out.read_text())["summary"]
    assert s["dh_only_held_out_mean_mm"]["mean"] > 1.0 and s["frames_held_out_mean_mm"]["mean"] < 0.02
    assert 0.7 < s["ratio_to_floor_mean"] < 1.4


def test_uncertainty_evaluate_compares_predicted_and_observed_spread(cli, tmp_path):
    out = tmp_path / "u.json"
    res = cli("uncertainty-evaluate", "--reps", 30, "--validation-poses", 40, "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert len(doc["combinations"]) == 19 and doc["dof"] == 41
    assert 0.6 < doc["ratio_min"] <= doc["ratio_max"] < 1.6  # 30 repetitions: ~13 % sampling error per std
    assert "dd2 + dd3" in res.out and "coverage" in res.out


def test_uncertainty_evaluate_rejects_too_few_repetitions(cli, tmp_path):
    res = cli("uncertainty-evaluate", "--reps", 1, "--out", tmp_path / "u.json")
    assert res.code == 2 and "--reps" in res.err and list(tmp_path.iterdir()) == []
