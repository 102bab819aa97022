"""One verdict per calibration, the right advice, and calibrate's default method (issue 26, items 5 and 7)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from calsim.models.dataset import Dataset
from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.optim.idmodels import MODELS, MODIFIERS, build_model, richer_models
from calsim.optim.misfit import suggest_models
from calsim.optim.plausibility import frame_owners, plausibility_warnings
from calsim.optim.problem import Problem
from calsim.optim.records import CalibrationRecord
from calsim.optim.verdict import VerdictKind, judge
from calsim.sim.campaign import simulate
from calsim.sim.joint_effects import GearError, JointEffects
from calsim.sim.noise import IsotropicNoise

ROBOT = load_robot("kr10-paper")
WORLD = make_world("table2", ROBOT, seed=0)
GEARS = JointEffects(gear_error=GearError.parse("2:0.05,3:0.05", 6))  # a gear error no model holds


def _data(n=50, noise=0.01, seed=1, effects=None) -> Dataset:
    return simulate(WORLD, n_poses=n, noise=IsotropicNoise(noise), seed=seed, effects=effects)


def _kind(cal) -> VerdictKind:
    return VerdictKind(cal.record.verdict["kind"])


# --- the verdict on built cases -------------------------------------------------------------------


def test_a_least_squares_fit_of_a_world_the_model_holds_fits_its_noise():
    cal = calibrate(ROBOT, _data(), method="lm")
    line = cal.record.verdict["line"]
    assert _kind(cal) is VerdictKind.FITS_NOISE and line.startswith("verdict: fits its noise")
    ratio = cal.record.misfit["sigma_ratio"]
    assert 0.8 < ratio < 1.2 and f"{ratio:.3g}x" in line
    assert not any("does not explain" in w or "search bounds" in w for w in cal.warnings)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lm_under_the_range_dependent_tracker_noise_is_not_told_it_stopped_short(seed):
    """The tracker model weighs rows unequally; lm minimises the unweighted sum of squares, which ends above the
    weighted minimum (1.2x against 0.997x for calsim run's default case): that is its own minimum, not stopping short."""
    from calsim.sim.noise import TrackerNoise

    data = simulate(WORLD, n_poses=20, noise=TrackerNoise(), seed=seed)
    cal = calibrate(ROBOT, data, method="lm")
    m = cal.record.misfit
    assert m["sigma_ratio_at_unweighted_minimum"] >= m["sigma_ratio"]
    assert m["sigma_ratio_at_estimate"] == pytest.approx(m["sigma_ratio_at_unweighted_minimum"], rel=0.05)  # lm ends at its own minimum
    assert _kind(cal) is not VerdictKind.STOPPED_SHORT, cal.record.verdict["line"]


def test_a_gear_error_world_is_a_misfit_with_richer_models_to_try():
    cal = calibrate(ROBOT, _data(effects=GEARS), method="lm")
    verdict = cal.record.verdict
    assert _kind(cal) is VerdictKind.MISFIT and cal.record.misfit["p_value"] < 0.01
    assert "does not explain the data" in verdict["line"] and "joint-frames" in verdict["advice"]
    assert verdict["sigma_ratio"] == cal.record.misfit["sigma_ratio"] > 1.2


def test_a_swarm_cut_short_is_told_to_use_lm_and_never_called_consistent(cli, tmp_path):
    """The issue's contradiction: "residual 0.962x ... consistent" then "not at the least-squares minimum"."""
    cal = calibrate(ROBOT, _data(n=30), method="pso-aco", budget=4000)
    verdict = cal.record.verdict
    assert _kind(cal) is VerdictKind.STOPPED_SHORT and "--method lm" in verdict["advice"]
    assert verdict["answer_fitness_mm"] > 1.1 * verdict["optimum_fitness_mm"]  # the polish reached far lower
    same = calibrate(ROBOT, _data(n=30), method="lm")  # the same data by least squares: no such verdict
    assert _kind(same) is VerdictKind.FITS_NOISE
    # and on the command line: figures in the misfit lines, one conclusion, the verdict, last before "wrote"
    data = tmp_path / "m.csv"
    assert cli("simulate", "--poses", 30, "--noise-mm", 0.01, "--out", data).code == 0
    res = cli("calibrate", data, "--method", "pso-aco", "--budget", 4000, "--out", tmp_path / "r.json")
    assert res.code == 0, res.err
    assert "consistent" not in res.out and "consistent" not in res.err
    verdicts = [line for line in res.err.splitlines() if line.startswith("verdict:")]
    assert len(verdicts) == 1 and "stopped short of the least-squares minimum" in verdicts[0]
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["verdict"]["kind"] == "stopped-short" and doc["verdict"]["line"] == verdicts[0]


def test_parameters_on_the_search_box_are_part_of_the_verdict():
    data = _data(n=30)
    problem = Problem.from_dataset(ROBOT, data)
    box = (np.full(problem.n_params, -0.01), np.full(problem.n_params, 0.01))  # far inside the table-2 errors (up to 0.22 mm)
    cal = calibrate(ROBOT, data, method="pso-aco", budget=4000, bounds=box)
    verdict = cal.record.verdict
    assert _kind(cal) is VerdictKind.STOPPED_SHORT and verdict["on_bounds"] and "on the search bounds" in verdict["line"]
    assert "--bound-mm" in verdict["advice"]
    assert set(verdict["on_bounds"]) <= set(problem.names)


def test_noise_free_data_are_not_tested_and_say_how_to_test():
    cal = calibrate(ROBOT, _data(noise=0.0), method="lm")
    assert _kind(cal) is VerdictKind.UNTESTED and "--noise-mm" in cal.record.verdict["advice"]


def test_judge_on_hand_made_misfit_blocks():
    base = {"tested": True, "sigma_ratio": 1.0, "p_value": 0.5, "dof": 100, "chi2": 100.0, "threshold": 0.01,
            "sigma_ratio_at_estimate": 1.0, "noise_source": "stated", "notes": []}
    common = dict(method="lm", least_squares=True, n_poses=40)
    assert judge(base, **common).kind is VerdictKind.FITS_NOISE
    assert "well below" not in judge(base, **common).line
    low = {**base, "chi2": 40.0, "sigma_ratio": 0.63}  # P(chi2(100) <= 40) ~ 1e-9: a stated noise far above the data's
    assert "well below" in judge(low, **common).line and judge(low, **common).kind is VerdictKind.FITS_NOISE
    short = {**base, "sigma_ratio_at_estimate": 3.0}
    assert judge(short, **common).kind is VerdictKind.STOPPED_SHORT
    assert judge({**short, "sigma_ratio_at_unweighted_minimum": 2.9}, **common).kind is VerdictKind.FITS_NOISE  # at its own minimum
    assert judge({**short, "sigma_ratio_at_unweighted_minimum": 1.5}, **common).kind is VerdictKind.STOPPED_SHORT
    assert judge(short, **common, regularised=True).kind is VerdictKind.FITS_NOISE  # a ridge is off the minimum on purpose
    flagged = {**base, "p_value": 1e-9, "sigma_ratio": 3.0, "sigma_ratio_at_estimate": 3.0}
    assert "no registered model is richer" in judge(flagged, **common, suggestion="").line
    both = judge({**flagged, "sigma_ratio_at_estimate": 9.0}, **common)  # stopped short, and a misfit at the minimum too
    assert both.kind is VerdictKind.STOPPED_SHORT and "does not explain the data" in both.line
    polish = {"method_fitness_mm": 1.0000001, "polish_fitness_mm": 1.0}
    assert judge(base, method="pso", least_squares=False, n_poses=40, polish=polish).kind is VerdictKind.FITS_NOISE


def test_the_verdict_survives_result_json_and_older_files_still_read():
    cal = calibrate(ROBOT, _data(n=30), method="lm")
    doc = cal.record.to_json()
    assert doc["verdict"]["kind"] == "fits-noise"
    assert CalibrationRecord.from_json(json.loads(json.dumps(doc))) == cal.record
    older = {k: v for k, v in doc.items() if k != "verdict"}
    assert CalibrationRecord.from_json(older).verdict is None and "verdict" not in replace(cal.record, verdict=None).to_json()


# --- the order of model richness ---------------------------------------------------------------------


ALL_MODELS = [m + (f"+{mod}" if mod else "") for m in MODELS for mod in ("", *MODIFIERS)]


@pytest.mark.parametrize("name", ALL_MODELS)
def test_every_suggested_model_holds_more_parameters(name):
    """An independent check of the order: a richer model has more parameters on the same arm."""
    count = lambda n: build_model(n, ROBOT).n_params  # noqa: E731
    richer = richer_models(name)
    assert name not in richer
    for other in richer:
        assert count(other) > count(name), (name, other)


def test_after_a_flagged_offsets_compliance_fit_richer_models_are_named():
    text = suggest_models("offsets+compliance")
    assert "dh+compliance" in text and "joint-frames" in text  # the issue: "no registered model is richer"
    assert suggest_models("joint-frames+gravity") == ""  # the richest registered model


# --- plausibility: the frame a large value belongs to, compliance in its own words ---------------------


def test_frame_like_parameters_are_named_as_the_base_height_and_the_tool_length():
    problem = Problem.from_dataset(ROBOT, _data(n=30))
    k = {n: i for i, n in enumerate(problem.names)}
    owners = frame_owners(problem, np.zeros(problem.n_params), [k["dd1"], k["dd6"], k["dalpha2"], k["da3"]])
    assert owners[k["dd1"]] == ("the base height", "base")  # joint 1 is vertical: dd1 moves every point up
    assert owners[k["dd6"]] == ("the tool length", "tool")  # the target on the J6 axis: dd6 moves it along the flange z
    assert k["dalpha2"] not in owners and k["da3"] not in owners


def test_a_raised_base_is_named_as_the_base_not_as_units(tmp_path):
    data = _data(n=30)
    raised = Dataset(data.q_deg, data.points_mm + [0.0, 0.0, 30.0], data.meta)  # the robot stands 30 mm higher than its file says
    cal = calibrate(ROBOT, raised, method="lm")
    text = " ".join(w for w in cal.warnings if "beyond what a real arm has" in w)
    assert "dd1 = 30" in text and "dd1 is the base height" in text and "base placement" in text
    assert "another unit" not in text  # nothing left to blame on units


def test_compliance_warnings_speak_of_compliance():
    problem = Problem.from_dataset(ROBOT, _data(n=30), model="dh+compliance")
    x = np.zeros(problem.n_params)
    c6 = problem.names.index("c6_urad_per_nm")
    x[c6] = 500.0
    (warning,) = plausibility_warnings(problem, x, problem.names)
    assert "compliance" in warning and "c6_urad_per_nm = 500" in warning and "N m/rad" in warning
    assert "lengths within" not in warning and "--units" not in warning


# --- the command line: default method, labelled intervals, run's closing line ---------------------------


def test_calibrate_defaults_to_lm_and_run_keeps_the_papers_method(cli, tmp_path):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--poses", 20, "--noise-mm", 0.01, "--out", data).code == 0
    res = cli("calibrate", data, "--quiet", "--out", tmp_path / "r.json")
    assert res.code == 0, res.err
    assert json.loads((tmp_path / "r.json").read_text())["method"] == "lm"
    flat = lambda text: " ".join(text.replace("│", " ").split())  # noqa: E731  (the help's boxes wrap lines)
    assert "default lm: least squares" in flat(cli("calibrate", "--help").out)
    assert "default pso-aco, the paper's subject" in flat(cli("run", "--help").out)
    ran = cli("run", "--poses", 12, "--validation-poses", 5, "--budget", 2000, "--no-record", "--quiet", "--out", tmp_path / "run")
    assert ran.code == 0 and json.loads((tmp_path / "run" / "result.json").read_text())["method"] == "pso-aco"


def test_a_swarms_printed_intervals_are_labelled_as_the_polishs_with_the_saved_answer_beside(cli, tmp_path):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--poses", 20, "--noise-mm", 0.01, "--out", data).code == 0
    res = cli("calibrate", data, "--method", "pso", "--budget", 3000, "--out", tmp_path / "r.json")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "r.json").read_text())
    header = next(line for line in res.out.splitlines() if line.startswith("uncertainty:"))
    assert "Gauss-Newton polish" in header and "'saved' is the value in result.json" in header
    da1 = next(line for line in res.out.splitlines() if line.startswith("  da1 "))
    assert f"saved {doc['parameters']['da1']:.4g}" in da1  # the saved answer's own value, not the polish's


def test_run_ends_with_its_distance_to_least_squares_and_the_noise_floor(cli, tmp_path):
    res = cli("run", "--poses", 20, "--validation-poses", 50, "--budget", 4000, "--no-record", "--quiet", "--out", tmp_path / "r")
    assert res.code == 0, res.err
    line = next(line for line in res.out.splitlines() if "least squares (LM's minimum) on the same data" in line)
    assert line.startswith("pso-aco held-out") and "noise floor" in line
    lm = cli("run", "--poses", 20, "--validation-poses", 50, "--method", "lm", "--no-record", "--quiet", "--out", tmp_path / "l")
    assert lm.code == 0 and "LM's minimum" not in lm.out
    # the figure is LM's own on the same data (same seed, same poses and noise), to the 3 digits printed
    figure = float(line.split("on the same data ")[1].split(" mm")[0])
    truth = json.loads((tmp_path / "l" / "result.json").read_text())["validation"]["truth"]["mean_mm"]
    assert figure == pytest.approx(truth, rel=6e-3)
