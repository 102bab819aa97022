"""Follow-ups of several targets per pose: held-out sets at their own tool, run --targets, counts,
the tool plate estimated on several targets, and several targets in the study options."""

import json

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot

ARM = load_robot("kr10-paper")
TRIANGLE_TEXT = "0,0,50;100,0,50;50,86.60254037844386,50"
TRIANGLE = np.array([[0.0, 0.0, 50.0], [100.0, 0.0, 50.0], [50.0, 50.0 * 3**0.5, 50.0]])


def _held_out_mean_at(tool, doc, val_csv):
    """Mean |calibrated model at ``tool`` - measured| over a held-out CSV, mm: kinematics straight from result.json's table."""
    ds = read_dataset(val_csv)
    predicted = K.positions(ARM.with_tool(tool), np.asarray(doc["error_table"]).reshape(-1), ds.q)
    return float(np.linalg.norm(predicted - ds.points_mm, axis=1).mean())


def test_validate_scores_a_held_out_set_at_its_own_tool(cli, tmp_path):
    data, val = tmp_path / "m.csv", tmp_path / "v.csv"
    # identification with one off-axis target, held out with another tool: the error table alone
    # cannot move the second tool's point correctly, so the figure must be computed at that tool
    assert cli("simulate", "--out", data, "--poses", 30, "--noise-mm", 0.01, "--tool-offset", "30,20,100").code == 0
    assert cli("simulate", "--out", val, "--poses", 40, "--seed", 1, "--noise-mm", 0.01, "--tool-offset", "-40,60,150").code == 0
    res = cli("calibrate", data, "--validate", val, "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "r.json").read_text())
    at_own = _held_out_mean_at((-40.0, 60.0, 150.0), doc, val)
    at_identification = _held_out_mean_at((30.0, 20.0, 100.0), doc, val)
    assert doc["validation"]["mean_mm"] == pytest.approx(at_own, rel=1e-9)
    assert at_identification > 10 * at_own  # the defect scored it here: ~90 mm off


def test_validate_at_another_tool_with_estimate_tool_is_refused(cli, tmp_path):
    data, val = tmp_path / "m.csv", tmp_path / "v.csv"
    assert cli("simulate", "--out", data, "--poses", 20, "--tool-offset", "30,20,100").code == 0
    assert cli("simulate", "--out", val, "--poses", 20, "--seed", 1, "--tool-offset", "-40,60,150").code == 0
    out = tmp_path / "r.json"
    res = cli("calibrate", data, "--validate", val, "--estimate", "tool", "--method", "lm", "--out", out, "--quiet")
    assert res.code == 2 and "measures target -40, 60, 150 mm" in res.err and len(res.err.strip().splitlines()) == 1
    assert not out.exists() and not (tmp_path / "calibrated.toml").exists()
    # the same tool is fine
    assert cli("simulate", "--out", val, "--poses", 20, "--seed", 1, "--tool-offset", "30,20,100").code == 0
    assert cli("calibrate", data, "--validate", val, "--estimate", "tool", "--method", "lm", "--out", out, "--quiet").code == 0


def test_run_with_targets_measures_both_sets_at_them(cli, tmp_path):
    folder = tmp_path / "run"
    res = cli("run", "--out", folder, "--poses", 12, "--validation-poses", 30, "--noise-mm", 0.01, "--method", "lm", "--targets", TRIANGLE_TEXT, "--no-record", "--quiet")
    assert res.code == 0, res.err
    ident, held_out = read_dataset(folder / "measurements.csv"), read_dataset(folder / "validation.csv")
    assert (ident.n_poses, ident.n_targets, held_out.n_poses, held_out.n_targets) == (12, 3, 30, 3)
    np.testing.assert_array_equal(held_out.targets_mm, np.tile(TRIANGLE, (30, 1)))
    doc = json.loads((folder / "result.json").read_text())
    assert doc["identifiability"]["rank"] == 23  # three targets: only dd2 + dd3 stays tied
    # the held-out figure, recomputed target by target from the table
    x = np.asarray(doc["error_table"]).reshape(-1)
    per_target = [K.positions(ARM.with_tool(t), x, held_out.q[k::3]) - held_out.points_mm[k::3] for k, t in enumerate(TRIANGLE)]
    assert doc["validation"]["mean_mm"] == pytest.approx(np.mean([np.linalg.norm(d, axis=1) for d in per_target]), rel=1e-9)
    assert doc["validation"]["truth"]["mean_mm"] < 0.02
    res = cli("run", "--out", tmp_path / "r2", "--targets", TRIANGLE_TEXT, "--tool-offset", "1,2,3", "--quiet")
    assert res.code == 2 and "not both" in res.err and not (tmp_path / "r2").exists()


def test_uncertainty_evaluate_with_targets(cli, tmp_path):
    out = tmp_path / "u.json"
    res = cli("uncertainty-evaluate", "--reps", 30, "--validation-poses", 40, "--targets", TRIANGLE_TEXT, "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert len(doc["combinations"]) == 23 and doc["dof"] == 3 * 20 * 3 - 23  # rows are (pose, target) pairs
    assert doc["config"]["targets_mm"] == TRIANGLE.tolist()
    assert doc["ratio_median_abs_deviation"] < 0.25
    assert doc["predicted_held_out_mean_mm"] == pytest.approx(doc["held_out_mean_mm"], rel=0.25)


def test_poses_and_targets_are_counted_apart(cli, tmp_path, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # the summary table unwrapped
    data, val = tmp_path / "m.csv", tmp_path / "v.csv"
    assert cli("simulate", "--out", data, "--poses", 12, "--noise-mm", 0.01, "--targets", TRIANGLE_TEXT).code == 0
    assert cli("simulate", "--out", val, "--poses", 30, "--seed", 1, "--noise-mm", 0.01, "--tool-offset", "30,20,100").code == 0
    res = cli("calibrate", data, "--validate", val, "--method", "lm", "--out", tmp_path / "r.json")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "r.json").read_text())
    assert (doc["n_poses"], doc["n_targets"], doc["n_rows"]) == (12, 3, 36)
    # not a terminal: the summary table prints as Markdown (cli/tables.py)
    table = [line.split("|") for line in res.out.splitlines() if line.startswith("| ") and ("calibrated" in line or "nominal" in line)]
    cells = [[c.strip() for c in row if c.strip()] for row in table]
    # set, poses, targets, model ...: 12 poses x 3 targets identified, 30 poses x 1 target held out
    assert [c[:4] for c in cells] == [
        ["identify", "12", "3", "nominal"], ["identify", "12", "3", "calibrated"],
        ["validate", "30", "1", "nominal"], ["validate", "30", "1", "calibrated"],
    ]
    from calsim.cli.output import summary_markdown
    from calsim.optim.records import CalibrationRecord

    text = summary_markdown(ARM, read_dataset(data), CalibrationRecord.from_json(doc), read_dataset(val), "t")
    assert "| set | poses | targets | model |" in text and "| identification | 12 | 3 | calibrated |" in text and "| validation | 30 | 1 | nominal |" in text
    one = tmp_path / "one.json"
    assert cli("calibrate", val, "--method", "lm", "--out", one, "--quiet").code == 0
    doc = json.loads(one.read_text())
    assert (doc["n_poses"], doc["n_targets"], doc["n_rows"]) == (30, 1, 30)


def test_study_option_takes_several_targets_with_bars(cli, tmp_path):
    from calsim.optim.studies.results import read_results

    spec = tmp_path / "s.toml"
    spec.write_text(f'repeats = 1\nvalidation_poses = 20\n[grid]\ntool_offsets_mm = ["{TRIANGLE_TEXT}"]\nnoise = [0.01]\nposes = [10]\nmethods = ["lm"]\n')
    assert cli("study", "--file", spec, "--out", tmp_path / "file", "--quiet", "--workers", 1).code == 0
    bars = TRIANGLE_TEXT.replace(";", "|")
    res = cli("study", "--tool-offsets", f"{bars}", "--noise", "0.01", "--poses", 10, "--methods", "lm", "--runs", 1,
              "--validation-poses", 20, "--out", tmp_path / "option", "--quiet", "--workers", 1)
    assert res.code == 0, res.err
    (from_file,), (from_option,) = read_results(tmp_path / "file"), read_results(tmp_path / "option")
    assert from_option.val_mean_mm == from_file.val_mean_mm and 0 < from_option.val_mean_mm < 0.02  # the same cell, bit for bit
    assert json.loads((tmp_path / "option" / "study.json").read_text())["grid"]["tool_offsets_mm"] == [
        ";".join(",".join(repr(float(v)) for v in t.split(",")) for t in TRIANGLE_TEXT.split(";"))
    ]
    res = cli("study", "--tool-offsets", "robot;1,2,3|4,5", "--out", tmp_path / "bad", "--quiet")
    assert res.code == 2 and len(res.err.strip().splitlines()) == 1 and not (tmp_path / "bad").exists()


def _plate_case(n_poses, seed):
    """Data of a plate turned by (0.01, -0.02, 0.015) rad about its centroid and shifted (0.5, -0.8, 0.3) mm,
    labelled with the nominal targets; Table-2 DH errors, noise-free."""
    from calsim.models.dataset import Dataset
    from calsim.models.error_sets import error_set_rng, make_error_table
    from calsim.models.transforms import rotation
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    table = make_error_table("table2", 6, rng=error_set_rng(0), length_mm=0.25, angle_rad=0.05)
    centre = TRIANGLE.mean(axis=0)
    placed = centre + np.array([0.5, -0.8, 0.3]) + (TRIANGLE - centre) @ rotation(np.array([0.01, -0.02, 0.015])).T
    ds = simulate(ARM, table, n_poses, noise=IsotropicNoise(0.0), seed=seed, targets_mm=placed)
    return Dataset(ds.q_deg, ds.points_mm, {**ds.meta, "tool_offsets_mm": TRIANGLE.tolist()}), placed


@pytest.mark.parametrize("estimate", [("tool",), ("base", "tool")])
def test_plate_jacobian_matches_finite_differences(rng, estimate):
    from calsim.optim.problem import Problem

    data, _ = _plate_case(6, 3)
    problem = Problem.from_dataset(ARM, data, estimate=estimate)
    assert problem.names[-6:] == ["tool_x_mm", "tool_y_mm", "tool_z_mm", "tool_rx_rad", "tool_ry_rad", "tool_rz_rad"]
    x = rng.uniform(-0.01, 0.01, problem.n_params)
    jac = problem.jacobian(x).reshape(-1, 3, problem.n_params)
    h = 1e-5
    for k in range(problem.n_params):
        step = np.zeros(problem.n_params)
        step[k] = h
        fd = (problem.predict(x + step) - problem.predict(x - step)) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], fd, atol=1e-4 + 1e-6 * np.abs(fd).max())


def test_estimate_tool_on_several_targets_places_the_plate():
    from calsim.optim.calibration import calibrate

    data, placed = _plate_case(20, 1)
    held_out, _ = _plate_case(50, 9)
    dh_only = calibrate(ARM, data, method="lm", validation=held_out)
    plate = calibrate(ARM, data, method="lm", validation=held_out, estimate=("tool",))
    assert dh_only.validation.mean_mm > 0.1  # noise-free held-out set: the DH errors of link 6 cannot tilt the plate
    assert plate.validation.mean_mm < 1e-6
    # rank 23 (DH) + 2: of the plate's six, four are link 6's DH errors again
    assert plate.identifiability.rank == 25 and plate.problem.n_params == 30
    assert set(plate.record.not_identified) == {"dd3", "dalpha6", "dtheta6", "tool_x_mm", "tool_z_mm"}
    # the reported targets with the reported DH errors put every held-out point where it was measured
    doc = plate.record.to_json()
    x = np.asarray(doc["error_table"]).reshape(-1)
    offsets = np.asarray(doc["frames"]["tool"]["offsets_mm"])
    for k, offset in enumerate(offsets):
        np.testing.assert_allclose(K.positions(ARM.with_tool(offset), x, held_out.q[k::3]), held_out.points_mm[k::3], atol=1e-6)
    assert not np.allclose(offsets, placed, atol=1e-3)  # only up to link 6's DH errors: the split is not identifiable


def test_cli_estimate_tool_on_several_targets(cli, tmp_path):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 15, "--noise-mm", 0.01, "--targets", TRIANGLE_TEXT).code == 0
    res = cli("calibrate", data, "--estimate", "tool", "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["identifiability"]["rank"] == 25 and len(doc["frames"]["tool"]["offsets_mm"]) == 3
    assert "placement of the target plate" in (tmp_path / "r-calibrated.toml").read_text()
    assert "rank 25 of 30" in cli("identifiability", "--poses", 15, "--targets", TRIANGLE_TEXT, "--estimate", "tool").out


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_study_floor_of_a_several_target_cell_is_at_its_targets():
    """The per-cell predicted floor against LM on noisy measurements of the same poses and targets."""
    from calsim.models.dataset import Dataset
    from calsim.optim.calibration import calibrate
    from calsim.optim.studies import runner
    from calsim.optim.studies.spec import canonical_tool, derived_seed
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    tool, zero, floors, actual = canonical_tool(TRIANGLE_TEXT), np.zeros((6, 4)), [], []
    for seed in range(2):
        floors.append(runner._floor("kr10-paper", tool, 10, seed, 100, 5.0, 0.01))
        exact = simulate(ARM, zero, 10, noise=IsotropicNoise(0.0), seed=seed, margin_deg=5.0, targets_mm=TRIANGLE)
        clean = simulate(ARM, zero, 100, noise=IsotropicNoise(0.0), seed=derived_seed(seed, "validation"), margin_deg=5.0, targets_mm=TRIANGLE)
        noise = np.random.default_rng(seed)
        for _ in range(10):
            noisy = Dataset(exact.q_deg, exact.points_mm + noise.normal(0.0, 0.01, exact.points_mm.shape), exact.meta)
            actual.append(calibrate(ARM, noisy, method="lm", validation=clean).validation.mean_mm)
    # computed at one flange-centre target instead (the defect), the floor was 0.0227 mm against 0.0123 mm measured
    assert np.mean(floors) == pytest.approx(np.mean(actual), rel=0.15)


def test_robust_line_counts_measured_points_of_several_targets(cli, tmp_path, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 12, "--noise-mm", 0.01, "--targets", TRIANGLE_TEXT, "--outliers", "0.1").code == 0
    res = cli("calibrate", data, "--robust", "--method", "lm", "--out", tmp_path / "r.json")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "r.json").read_text())
    discounted = doc["robust"]["discounted"]
    assert 0 < len(discounted) and max(discounted) < 36  # row indices of (pose, target) pairs
    assert f"discounted {len(discounted)} of 36 measured points (12 poses x 3 targets)" in res.out


def test_plate_goes_through_the_dh_model_as_through_the_robot(rng):
    """FrameModel takes the identification model or a Robot (its dh model): the plate is the same either way."""
    from calsim.optim.frames import FrameModel
    from calsim.optim.idmodels import DHModel

    data, _ = _plate_case(5, 4)
    poses = K.prepare_poses(ARM, data.q, data.targets_mm)
    frames = FrameModel(base=True, tool=True, plate_targets_mm=TRIANGLE)
    x = rng.uniform(-0.01, 0.01, ARM.n_params + frames.n_extra)
    np.testing.assert_array_equal(frames.predict(DHModel(ARM), x, poses), frames.predict(ARM, x, poses))
    np.testing.assert_array_equal(frames.jacobian(DHModel(ARM), x, poses), frames.jacobian(ARM, x, poses))
    assert frames.describe(DHModel(ARM), x) == frames.describe(ARM, x)


def test_plate_with_another_model_is_one_line(cli, tmp_path):
    from calsim.files.exceptions import InputError
    from calsim.optim.frames import frame_model
    from calsim.optim.idmodels import build_model

    data, _ = _plate_case(5, 4)
    poses = K.prepare_poses(ARM, data.q, data.targets_mm)
    with pytest.raises(InputError, match="dh model only"):
        frame_model(build_model("dh-hayati", ARM), ("tool",), poses, data.points_mm)
    res = cli("identifiability", "--poses", 8, "--targets", TRIANGLE_TEXT, "--estimate", "tool", "--model", "dh-hayati")
    assert res.code == 2 and "dh model only" in res.err and res.err.count("\n") == 1


def test_validate_at_another_tool_with_another_model_is_refused(cli, tmp_path):
    data, val = tmp_path / "m.csv", tmp_path / "v.csv"
    assert cli("simulate", "--out", data, "--poses", 20, "--tool-offset", "30,20,100").code == 0
    assert cli("simulate", "--out", val, "--poses", 20, "--seed", 1, "--tool-offset", "-40,60,150").code == 0
    out = tmp_path / "r.json"
    res = cli("calibrate", data, "--validate", val, "--model", "dh-hayati", "--method", "lm", "--out", out, "--quiet")
    assert res.code == 2 and "model 'dh-hayati'" in res.err and res.err.count("\n") == 1
    assert not out.exists()
    # held out at the identification's own tool, the model validates as before
    assert cli("simulate", "--out", val, "--poses", 20, "--seed", 1, "--tool-offset", "30,20,100").code == 0
    assert cli("calibrate", data, "--validate", val, "--model", "dh-hayati", "--method", "lm", "--out", out, "--quiet").code == 0


def test_estimated_tool_of_a_longer_model_is_described_from_its_own_entries(cli, tmp_path):
    """result.json's frames.tool reads the tool block after the model's 42 entries, not after 24."""
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 25, "--noise-mm", 0.01).code == 0
    res = cli("calibrate", data, "--model", "joint-frames", "--estimate", "tool", "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "r.json").read_text())
    names = ("tool_x_mm", "tool_y_mm", "tool_z_mm")
    assert doc["frames"]["tool"]["correction"] == {n: doc["parameters"][n] for n in names}
