"""`calsim calibrate`, `run` and `compare` end to end, and their handling of bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import Dataset, header, read_dataset, write_dataset

DATA = Path(__file__).resolve().parent.parent / "data"
RESULT_KEYS = {"method", "seed", "config", "error_table", "fitness_mm", "rms_mm", "max_mm", "validation", "identifiability", "history", "nfev", "wall_s", "calsim_version"}


def test_calibrate_writes_the_designed_result_json(cli, tmp_path):
    out = tmp_path / "result.json"
    res = cli("calibrate", DATA / "table2-n20.csv", "--method", "pso-aco", "--seed", 0, "--validate", DATA / "table2-n20-val.csv", "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert RESULT_KEYS <= set(doc)
    assert np.array(doc["error_table"]).shape == (6, 4)
    assert doc["identifiability"]["rank"] == 19 and doc["identifiability"]["n_params"] == 24
    assert set(doc["validation"]) >= {"n", "mean_mm", "rms_mm", "max_mm"} and doc["validation"]["n"] == 200
    # the default budget of 40,000 evaluations: 200 to start, then 241 per iteration (200 moved, 40
    # perturbed, 1 eq.-(2) candidate): 165 whole iterations and a 166th that spends the last 35
    assert len(doc["history"]) == 166 and doc["history"][-1] == doc["fitness_mm"]
    assert doc["nfev"] == 40_000 and doc["history_nfev"][-2:] == [200 + 165 * 241, 40_000]
    assert doc["config"]["particles"] == 200 and "PheromoneStep" in doc["config"]["refine"]
    assert "calibrated" in res.out


def test_calibrate_is_reproducible(cli, tmp_path):
    docs = []
    for name in ("a", "b"):
        assert cli("calibrate", DATA / "table2-n20-noise10um.csv", "--method", "pso", "--out", tmp_path / f"{name}.json", "--quiet").code == 0
        doc = json.loads((tmp_path / f"{name}.json").read_text())
        doc.pop("wall_s")
        docs.append(doc)
    assert docs[0] == docs[1]


def _dataset_variant(tmp_path, transform):
    ds = read_dataset(DATA / "table2-n20.csv")
    q, p = transform(ds.q_deg.copy(), ds.points_mm.copy())
    path = tmp_path / "bad.csv"
    # written by hand: write_dataset itself refuses NaN, and these files are meant to be bad
    rows = [",".join(header(q.shape[1]))] + [",".join(repr(float(v)) for v in (*a, *b)) for a, b in zip(q, p)]
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda t: _dataset_variant(t, lambda q, p: (q, np.where(np.arange(20)[:, None] == 3, np.nan, p))), "finite"),
        (lambda t: _dataset_variant(t, lambda q, p: (q[:, :5], p)), "joint"),
        (lambda t: _dataset_variant(t, lambda q, p: (q[:5], p[:5])), "at least 7 poses"),
        (lambda t: _dataset_variant(t, lambda q, p: (q, p / 1000.0)), "metres"),
    ],
)
def test_bad_calibration_data_gives_one_line_exit_2_and_no_result(cli, tmp_path, make, message):
    path = make(tmp_path)
    out = tmp_path / "result.json"
    res = cli("calibrate", path, "--out", out, "--quiet")
    assert res.code == 2, res.err
    assert message in res.err and len(res.err.strip().splitlines()) == 1
    assert not out.exists()


def test_missing_column_is_an_input_error(cli, tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm\n" + "0,0,0,0,0,0,1,2\n" * 20)
    res = cli("calibrate", path, "--out", tmp_path / "r.json")
    assert res.code == 2 and "missing z_mm" in res.err and not (tmp_path / "r.json").exists()


def test_unknown_method_fails_before_reading_data(cli, tmp_path):
    res = cli("calibrate", tmp_path / "nonexistent.csv", "--method", "magic", "--out", tmp_path / "r.json")
    assert res.code == 2 and "unknown method 'magic'" in res.err


def test_joint_angles_outside_the_limits_warn_but_run(cli, tmp_path):
    path = _dataset_variant(tmp_path, lambda q, p: (np.where(np.arange(20)[:, None] == 0, q + [0, 400, 0, 0, 0, 0], q), p))
    res = cli("calibrate", path, "--method", "lm", "--out", tmp_path / "r.json")
    assert res.code == 0 and "outside the robot's limits" in res.err
    assert (tmp_path / "r.json").exists()


def test_run_on_its_defaults_writes_a_complete_run_folder(cli, tmp_path):
    out = tmp_path / "run"
    res = cli("run", "--out", out, "--quiet")
    assert res.code == 0, res.err
    assert "laser-tracker model" in res.out  # the noise in force is stated
    assert {"result.json", "measurements.csv", "measurements.json", "validation.csv", "validation.json"} <= {p.name for p in out.iterdir()}
    doc = json.loads((out / "result.json").read_text())
    assert doc["method"] == "pso-aco" and doc["validation"]["n"] == 200
    assert doc["validation"]["truth"]["mean_mm"] < 1.0  # calibrated well below the ~20 mm nominal error


def test_run_refuses_a_non_empty_folder(cli, tmp_path):
    (tmp_path / "x").write_text("")
    res = cli("run", "--out", tmp_path, "--quiet")
    assert res.code == 2 and "not empty" in res.err


def test_compare_writes_table3_files_with_the_seed_reference(cli, tmp_path):
    res = cli("compare", "--methods", "pso,pso-aco,lm", "--runs", 2, "--out", tmp_path)
    assert res.code == 0, res.err
    md = (tmp_path / "compare.md").read_text()
    assert "3.12" in md and "5.39" in md and "rank-sum" in md
    doc = json.loads((tmp_path / "compare.json").read_text())
    assert [m["method"] for m in doc["methods"]] == ["pso", "pso-aco", "lm"]
    assert len(doc["ranksums"]) == 3
    assert (tmp_path / "compare.csv").read_text().startswith("method,runs,fitness_mean")


def test_compare_rejects_unknown_methods_before_running(cli, tmp_path):
    res = cli("compare", "--methods", "pso,nope", "--out", tmp_path)
    assert res.code == 2 and "nope" in res.err and list(tmp_path.iterdir()) == []


def test_units_m_converts_a_metres_export_and_mm_still_refuses_it(cli, tmp_path):
    ds = read_dataset(DATA / "table2-n20.csv")
    metres = tmp_path / "m.csv"
    write_dataset(metres, Dataset(ds.q_deg, ds.points_mm / 1000.0))
    refused = cli("calibrate", metres, "--method", "lm", "--out", tmp_path / "refused.json", "--quiet")
    assert refused.code == 2 and "look like metres" in refused.err and "--units m" in refused.err
    assert not (tmp_path / "refused.json").exists()
    # not m.json: that name is m.csv's sidecar, which an output may not take
    assert cli("calibrate", metres, "--units", "m", "--method", "lm", "--out", tmp_path / "from-m.json", "--quiet").code == 0
    assert cli("calibrate", DATA / "table2-n20.csv", "--method", "lm", "--out", tmp_path / "from-mm.json", "--quiet").code == 0
    in_m, in_mm = (json.loads((tmp_path / f"from-{n}.json").read_text()) for n in ("m", "mm"))
    np.testing.assert_allclose(in_m["error_table"], in_mm["error_table"], atol=1e-9)


@pytest.mark.parametrize("units, data, message", [("km", "table2-n20.csv", "unknown length unit 'km'"), ("m", "table2-n20.csv", "1000x too large")])
def test_bad_units_give_one_line_and_no_result(cli, tmp_path, units, data, message):
    res = cli("calibrate", DATA / data, "--units", units, "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("method", ["lm", "pso-aco"])
def test_a_wrong_tool_offset_is_absorbed_with_a_warning_naming_the_likely_causes(cli, tmp_path, method):
    """Issue 17: --tool-offset 0,0,50 on a flange-centre target gave dd6 = -50 mm, CONVERGED, no word."""
    assert cli("simulate", "--robot", "kr10-paper", "--poses", 20, "--noise-mm", 0.01, "--out", tmp_path / "m.csv").code == 0
    res = cli("calibrate", tmp_path / "m.csv", "--tool-offset", "0,0,50", "--method", method, "--quiet", "--out", tmp_path / "r.json")
    assert res.code == 0, res.err
    text = " ".join(res.err.split())
    assert "dd6 = -49.9" in text and "beyond what a real arm has" in text and "wrong tool offset" in text
    doc = json.loads((tmp_path / "r.json").read_text())
    assert any("dd6 = -49.9" in w for w in doc["warnings"])
    # the right tool offset: no such warning, and no warnings key at all
    assert cli("calibrate", tmp_path / "m.csv", "--method", method, "--quiet", "--out", tmp_path / "ok.json").code == 0
    assert "warnings" not in json.loads((tmp_path / "ok.json").read_text())
