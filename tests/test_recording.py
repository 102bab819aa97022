"""Rerun recordings, read back from the .rrd file."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk as rc

from calsim.cli.calibrate_cmd import execute_run
from calsim.models.dataset import read_dataset
from calsim.models.error_sets import param_names
from calsim.models.robot import load_robot
from calsim.optim.metrics import residual_vectors

DATA = Path(__file__).resolve().parent.parent / "data"


def read_back(path):
    """entity path -> list of (is_static, {column: values})."""
    out = {}
    for chunk in rc.RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        cols = {name: batch.column(i).to_pylist() for i, name in enumerate(batch.schema.names) if name != "log_time"}
        out.setdefault(chunk.entity_path.lstrip("/"), []).append((chunk.is_static, cols))
    return out


def scalars(entries):
    rows = [(i, v[0]) for static, cols in entries if not static for i, v in zip(cols.get("iteration", cols.get("pose", cols.get("validation_pose", []))), cols["Scalars:scalars"])]
    return np.array([v for _, v in sorted(rows)])


def verify(path, tmp_path):
    env = dict(os.environ, HOME=str(tmp_path))  # the rerun CLI writes analytics config under HOME
    rerun = Path(sys.executable).with_name("rerun")
    proc = subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("run") / "r"
    doc = execute_run(folder, quiet=True, echo=False)
    return folder, doc, read_back(folder / "run.rrd")


def test_run_recording_has_the_documented_entity_paths(run_folder):
    _, _, entities = run_folder
    expected = [
        "world/robot/nominal/links", "world/robot/actual/links", "world/robot/calibrated/links",
        "world/robot/calibrated/frames", "world/tracker", "world/measured",
        "world/predicted/nominal", "world/predicted/calibrated", "world/error_arrows/nominal", "world/error_arrows/calibrated",
        "convergence/pso-aco/best", "convergence/pso-aco/mean", "convergence/pso-aco/pheromone", "convergence/pso-aco/diversity",
        "params/final_error", "summary",
    ]
    expected += [f"errors/{stage}/{axis}" for stage in ("before", "after") for axis in ("x", "y", "z", "abs")]
    expected += [f"errors/validation/{stage}/{axis}" for stage in ("before", "after") for axis in ("x", "y", "z", "abs")]
    expected += [f"params/{name}/{kind}" for name in param_names(6) for kind in ("estimate", "truth")]
    missing = [p for p in expected if p not in entities]
    assert not missing


def test_convergence_has_one_row_per_iteration_ending_at_the_result_fitness(run_folder):
    _, doc, entities = run_folder
    best = scalars(entities["convergence/pso-aco/best"])
    assert len(best) == doc["nit"] == 166  # pso-aco at the default 40,000 evaluations: 200 + 165 x 241, then a partial 166th iteration
    assert best[-1] == doc["fitness_mm"]


def test_logged_after_errors_equal_the_results(run_folder):
    folder, doc, entities = run_folder
    robot = load_robot()
    data = read_dataset(folder / "measurements.csv")
    err = residual_vectors(robot, np.array(doc["error_table"]).reshape(-1), data)
    np.testing.assert_allclose(scalars(entities["errors/after/abs"]), np.linalg.norm(err, axis=1), rtol=1e-12)
    np.testing.assert_allclose(scalars(entities["errors/after/x"]), err[:, 0], rtol=1e-12)
    assert scalars(entities["errors/after/abs"]).sum() == pytest.approx(doc["fitness_mm"], rel=1e-12)
    assert len(scalars(entities["errors/validation/after/abs"])) == 200


def test_arm_is_drawn_at_every_measured_pose(run_folder):
    _, _, entities = run_folder
    poses = sorted(p for static, cols in entities["world/robot/calibrated/links"] if not static for p in cols["pose"])
    assert poses == list(range(20))


def test_static_data_is_static(run_folder):
    _, _, entities = run_folder
    for path in ("world/measured", "world/tracker", "summary", "params/final_error", "world/predicted/calibrated"):
        assert all(static for static, _ in entities[path]), path
    assert any(not static and "pose" in cols for static, cols in entities["world/robot/nominal/links"])


def test_non_identifiable_parameters_are_marked(run_folder):
    _, _, entities = run_folder
    marked = set()
    for static, cols in entities["params"]:
        for key, values in cols.items():
            if key.endswith("not_identifiable"):
                marked |= set(values[0])
    assert marked == {"dd3", "dtheta5", "dd5", "dalpha6", "dtheta6"}
    labelled = {
        name for name in param_names(6)
        for static, cols in entities[f"params/{name}/estimate"] if static
        for label in cols.get("SeriesLines:names", []) if "not identifiable" in str(label)
    }
    assert labelled == marked


def test_summary_holds_the_before_after_table_and_identifiability(run_folder):
    _, _, entities = run_folder
    text = entities["summary"][0][1]["TextDocument:text"][0][0]
    assert "| identification | 20 | nominal |" in text and "| validation | 200 | calibrated |" in text
    assert "rank 19 of 24" in text and "dd2 + dd3" in text


def test_run_recording_verifies(run_folder, tmp_path):
    folder, _, _ = run_folder
    verify(folder / "run.rrd", tmp_path)


def test_compare_records_one_series_per_method_and_run(cli, tmp_path):
    rrd = tmp_path / "compare.rrd"
    assert cli("compare", "--methods", "pso,lm", "--runs", 2, "--rrd", rrd).code == 0
    entities = read_back(rrd)
    for method in ("pso", "lm"):
        for run in (1, 2):
            assert f"convergence/{method}/run{run}/best" in entities
    assert "rank-sum" in entities["summary"][0][1]["TextDocument:text"][0][0]
    verify(rrd, tmp_path)


def test_calibrate_with_rrd_on_bad_data_writes_no_recording(cli, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm\n" + "0,0,0,0,0,0,0.1,0.2,0.3\n" * 20)
    res = cli("calibrate", bad, "--rrd", tmp_path / "c.rrd", "--out", tmp_path / "r.json")
    assert res.code == 2 and not (tmp_path / "c.rrd").exists() and not (tmp_path / "r.json").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.csv"]


@pytest.mark.parametrize("stop", [KeyboardInterrupt, RuntimeError], ids=["Ctrl-C", "a failure"])
def test_a_run_stopped_halfway_leaves_no_recording_and_no_folder(tmp_path, monkeypatch, stop):
    """Issue 17, classes 1 and 2: an interrupted or failed run writes nothing; the same command then runs."""
    import calsim.optim.calibration as calibration

    real_identify = calibration.identify

    def stopped(*args, **kwargs):
        raise stop("stopped")

    monkeypatch.setattr(calibration, "identify", stopped)
    folder = tmp_path / "r"
    with pytest.raises(stop):
        execute_run(folder, quiet=True, echo=False, method="lm", poses=10, validation_poses=10)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(calibration, "identify", real_identify)
    execute_run(folder, quiet=True, echo=False, method="lm", poses=10, validation_poses=10)
    assert "world/measured" in read_back(folder / "run.rrd") and (folder / "result.json").is_file()


def test_a_killed_process_leaves_no_recording(tmp_path):
    target = tmp_path / "k.rrd"
    script = (
        "import os, signal, numpy as np, rerun as rr\n"
        "from calsim.cli.recording import recording\n"
        f"with recording({str(target)!r}) as rec:\n"
        "    rec.log('world/measured', rr.Points3D(np.zeros((5, 3))), static=True)\n"
        "    rec.flush()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True)
    assert proc.returncode != 0
    assert not target.exists()


def test_view_checks_the_file_and_names_the_viewer(cli, run_folder, tmp_path):
    folder, _, _ = run_folder
    res = cli("view", folder / "run.rrd", "--print-command")
    assert res.code == 0 and res.out.strip().endswith("run.rrd") and "rerun" in res.out
    assert cli("view", tmp_path / "missing.rrd").code == 2


def test_recording_of_a_base_and_tool_calibration(cli, tmp_path):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--tool-offset", "30,20,100", "--poses", 30, "--noise-mm", 0.01, "--out", data).code == 0
    rrd = tmp_path / "frames.rrd"
    res = cli("calibrate", data, "--method", "lm", "--estimate", "base,tool", "--rrd", rrd, "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 0, res.err
    entities = read_back(rrd)
    assert "params/base_rz_rad/estimate" in entities and "params/tool_x_mm/estimate" in entities
    doc = json.loads((tmp_path / "r.json").read_text())
    assert scalars(entities["errors/after/abs"]).sum() == pytest.approx(doc["fitness_mm"], rel=1e-9)
    # the drawn arm ends where the calibrated model puts the target
    rows = sorted(
        (pose, strips[0]) for static, cols in entities["world/robot/calibrated/links"] if not static
        for pose, strips in zip(cols["pose"], cols["LineStrips3D:strips"])
    )
    predicted = entities["world/predicted/calibrated"][0][1]["Points3D:positions"][0]
    ends = np.array([strip[-1] for _, strip in rows])
    assert np.abs(ends - np.array(predicted)).max() < 1e-6
    verify(rrd, tmp_path)


def test_recording_draws_the_arm_of_a_non_dh_model(cli, tmp_path):
    """joint-frames has no DH table: the drawn calibrated arm is the model's own chain, so its
    strips end at the model's predicted targets (a DH arm from zero DH errors would end at the nominal's)."""
    rrd = tmp_path / "jf.rrd"
    res = cli("calibrate", DATA / "table2-n20-noise10um.csv", "--method", "lm", "--model", "joint-frames", "--rrd", rrd, "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 0, res.err
    entities = read_back(rrd)
    ends = {
        name: np.array([s[0][-1] for _, s in sorted(
            (pose, strips) for static, cols in entities[f"world/robot/{name}/links"] if not static
            for pose, strips in zip(cols["pose"], cols["LineStrips3D:strips"])
        )])
        for name in ("nominal", "calibrated")
    }
    for name in ("nominal", "calibrated"):
        predicted = np.array(entities[f"world/predicted/{name}"][0][1]["Points3D:positions"][0])
        assert np.abs(ends[name] - predicted).max() < 1e-6
    assert np.abs(ends["calibrated"] - ends["nominal"]).max() > 0.1  # the calibration moved the arm
    doc = json.loads((tmp_path / "r.json").read_text())
    assert [n for n in doc["parameters"] if f"params/{n}/estimate" not in entities] == []  # the model's own parameters
    verify(rrd, tmp_path)
