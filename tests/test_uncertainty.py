"""Parameter uncertainty: predicted spread against repeated noisy identifications, interval coverage,
the predicted held-out error against docs/design.md's noise floor, degenerate data, result.json."""

import json
from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import Dataset, read_dataset
from calsim.models.error_sets import make_error_table
from calsim.models.robot import load_robot
from calsim.optim.identifiability import analyse
from calsim.optim.local import LevenbergMarquardt, identifiable_basis
from calsim.optim.problem import Problem
from calsim.optim.registry import solve
from calsim.optim.report import calibration_record, check_dataset
from calsim.optim.uncertainty import basis_and_quantities, format_summary, parameter_uncertainty
from calsim.sim.noise import IsotropicNoise
from calsim.sim.poses import sample_poses
from calsim.sim.campaign import simulate
from calsim.sim.tracker import VirtualTracker

DATA = Path(__file__).resolve().parent.parent / "data"
SIGMA = 0.01
LM = LevenbergMarquardt()


def repeated_fits(robot, table, q_deg, reps, rng, estimate=(), q_val_deg=None):
    """LM on `reps` noisy copies of one pose set (isotropic SIGMA on the MuJoCo-measured true points).

    Returns the identifiable-quantity estimates (reps, L), predicted stds (reps, L), sigma-hats (reps,),
    the quantities' labels, the noise-free fit's quantity values (L,), and, with q_val_deg, the
    held-out truth mean error (reps,) and its prediction (reps,)."""
    clean = VirtualTracker(robot, table).true_positions(np.radians(q_deg))
    problem0 = Problem.from_dataset(robot, Dataset(q_deg, clean), estimate=estimate)
    labels = [label for label, _ in basis_and_quantities(problem0)[1]]
    reference = parameter_uncertainty(problem0, LM.solve(problem0).x).quantity_values()
    values, stds, sigmas, actual, predicted = [], [], [], [], []
    if q_val_deg is not None:
        val_points = VirtualTracker(robot, table).true_positions(np.radians(q_val_deg))
        held_out = Dataset(q_val_deg, val_points)
    for _ in range(reps):
        data = Dataset(q_deg, clean + SIGMA * rng.standard_normal(clean.shape))
        problem = Problem.from_dataset(robot, data, estimate=estimate)
        x = LM.solve(problem).x
        unc = parameter_uncertainty(problem, x)
        values.append(unc.quantity_values())
        stds.append(unc.quantity_std())
        sigmas.append(unc.sigma_mm)
        if q_val_deg is not None:
            val = problem.for_dataset(held_out)
            actual.append(val.position_errors(x).mean())
            predicted.append(unc.predict(val.jacobian_at(val.poses.q, x))["mean_mm"])
    return np.array(values), np.array(stds), np.array(sigmas), labels, reference, np.array(actual), np.array(predicted)


@pytest.fixture(scope="module")
def paper():
    return load_robot("kr10-paper")


@pytest.fixture(scope="module")
def table2_repeats(paper):
    tracker = VirtualTracker(paper, np.zeros((6, 4)))
    q = sample_poses(tracker, 20, np.random.default_rng(3))
    q_val = sample_poses(tracker, 300, np.random.default_rng(4))
    return repeated_fits(paper, make_error_table("table2", 6), q, 200, np.random.default_rng(5), q_val_deg=q_val)


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_predicted_std_matches_the_spread_of_200_lm_estimates_per_combination(table2_repeats):
    values, stds, _, labels, _, _, _ = table2_repeats
    assert len(labels) == 19 and {"dd2 + dd3", "da5 - 160*dtheta5", "dd5 + 160*dalpha5"} <= set(labels)
    spread = values.std(axis=0, ddof=1)
    predicted = np.sqrt(np.mean(stds**2, axis=0))  # the RMS of what each single fit reports
    ratio = predicted / spread
    worst = labels[int(np.argmax(np.abs(ratio - 1)))]
    assert np.all(np.abs(ratio - 1) < 0.20), f"{worst}: predicted / observed = {ratio.max():.3f} .. {ratio.min():.3f}"
    # with 200 repetitions the sampling error of a std is 5 %: most combinations are far closer than 20 %
    assert np.median(np.abs(ratio - 1)) < 0.06


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_sigma_from_the_residuals_is_unbiased_and_intervals_cover_95_percent(table2_repeats):
    values, stds, sigmas, _, reference, _, _ = table2_repeats
    assert abs(np.mean(sigmas**2) / SIGMA**2 - 1) < 0.06  # E[|r|^2 / (3N - L)] = sigma^2
    # the noise-free fit is what the noisy estimates scatter around; 95 % Student-t intervals
    from scipy.stats import t

    half = t.ppf(0.975, 60 - 19) * stds
    coverage = np.mean(np.abs(values - reference) <= half)
    assert 0.93 <= coverage <= 0.97


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_predicted_held_out_error_matches_the_actual_over_repetitions(table2_repeats):
    *_, actual, predicted = table2_repeats
    assert abs(np.mean(predicted) / np.mean(actual) - 1) < 0.10


def test_predicted_held_out_error_meets_the_design_noise_floor(paper):
    # docs/design.md (independent implementation): N = 20, sigma = 0.01 mm -> held-out mean 0.012 mm, a mean of
    # 10 seeds. A single run's held-out mean scatters by about 20 %, so a 10-seed mean carries about 6 %
    # sampling error (here: seeds 100-139 give 0.0109 actual, 0.0106 predicted); hence 15 %.
    table = make_error_table("table2", 6)
    predicted = []
    for s in range(10):
        data = simulate(paper, table, 20, noise=IsotropicNoise(SIGMA), seed=100 + s)
        held_out = simulate(paper, table, 500, noise=IsotropicNoise(0.0), seed=1000 + s)
        problem = Problem.from_dataset(paper, data)
        x = LM.solve(problem).x
        val = problem.for_dataset(held_out)
        predicted.append(parameter_uncertainty(problem, x, sigma_mm=SIGMA).predict(val.jacobian_at(val.poses.q, x))["mean_mm"])
    assert abs(np.mean(predicted) / 0.012 - 1) <= 0.15


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_frames_model_uncertainty_matches_the_spread_too(paper):
    robot = paper.with_tool((30.0, 20.0, 100.0))
    q = sample_poses(VirtualTracker(robot, np.zeros((6, 4))), 30, np.random.default_rng(8))
    values, stds, _, labels, _, _, _ = repeated_fits(robot, make_error_table("table2", 6), q, 150, np.random.default_rng(9), estimate=("base", "tool"))
    assert len(labels) == 26 and "dtheta1 + base_rz_rad" in labels and "dd1 + base_z_mm" in labels
    ratio = np.sqrt(np.mean(stds**2, axis=0)) / values.std(axis=0, ddof=1)
    assert np.all(np.abs(ratio - 1) < 0.20)


def test_uncertainty_uses_the_basis_lm_estimates(paper):
    problem = Problem.from_dataset(paper, read_dataset(DATA / "table2-n20-noise10um.csv"))
    basis, quantities = basis_and_quantities(problem)
    assert np.array_equal(basis, identifiable_basis(problem))
    report = analyse(problem.jacobian(np.zeros(24)), problem.names, problem.length_mask)
    assert [n for n, b in zip(problem.names, basis) if b] == list(report.identifiable)
    assert set(report.combinations) <= {label for label, _ in quantities}
    # an independent covariance: the plain normal-equations inverse, no scaling or SVD
    x = LM.solve(problem).x
    unc = parameter_uncertainty(problem, x)
    jac = problem.jacobian(x)[:, basis]
    sigma2 = np.sum(problem.residuals(x) ** 2) / (60 - 19)
    np.testing.assert_allclose(unc.covariance, sigma2 * np.linalg.inv(jac.T @ jac), rtol=1e-6)


# --- degenerate data ----------------------------------------------------------------------------


def _json(unc):
    return json.loads(json.dumps(unc.to_dict(), allow_nan=False))


def _noisy(paper, q_deg, seed=0):
    points = VirtualTracker(paper, make_error_table("table2", 6)).true_positions(np.radians(q_deg))
    return Dataset(q_deg, points + SIGMA * np.random.default_rng(seed).standard_normal(points.shape))


def test_all_poses_equal_reports_the_three_determined_quantities(paper):
    q = np.tile([10.0, -80.0, 20.0, 30.0, 40.0, 50.0], (20, 1))
    problem = Problem.from_dataset(paper, _noisy(paper, q))
    unc = parameter_uncertainty(problem, LM.solve(problem).x)
    doc = _json(unc)
    assert doc["rank"] == 3 and doc["dof"] == 57 and len(doc["combinations"]) == 3
    assert doc["sigma_mm"] == pytest.approx(SIGMA, rel=0.4)
    assert all(e["std"] is not None and np.isfinite(e["std"]) for e in doc["combinations"].values())


def test_fewer_poses_than_parameters_gives_undefined_std_with_a_reason(paper):
    q = sample_poses(VirtualTracker(paper, np.zeros((6, 4))), 5, np.random.default_rng(1))
    problem = Problem.from_dataset(paper, _noisy(paper, q))
    unc = parameter_uncertainty(problem, LM.solve(problem).x)
    doc = _json(unc)
    assert doc["rank"] == 15 and doc["dof"] == 0 and doc["sigma_mm"] is None
    assert all(e["std"] is None and e["ci95"] is None for e in doc["combinations"].values())
    assert "no residual degrees of freedom" in doc["notes"][0]
    assert unc.predict(problem.jacobian_at(problem.poses.q))["mean_mm"] is None


def test_a_joint_that_never_moves_loses_quantities_but_stays_finite(paper):
    q = sample_poses(VirtualTracker(paper, np.zeros((6, 4))), 20, np.random.default_rng(2))
    q[:, 3] = 15.0  # joint 4 frozen
    problem = Problem.from_dataset(paper, _noisy(paper, q))
    unc = parameter_uncertainty(problem, LM.solve(problem).x)
    doc = _json(unc)
    assert doc["rank"] < 19 and doc["dof"] == 60 - doc["rank"]
    assert all(np.isfinite(e["std"]) for e in doc["combinations"].values())


def test_known_sigma_uses_normal_intervals():
    problem = Problem.from_dataset(load_robot("kr10-paper"), read_dataset(DATA / "table2-n20-noise10um.csv"))
    x = LM.solve(problem).x
    given = parameter_uncertainty(problem, x, sigma_mm=0.02)
    estimated = parameter_uncertainty(problem, x)
    assert not given.sigma_estimated and given.t_factor == pytest.approx(1.959964, rel=1e-6)
    np.testing.assert_allclose(given.std, estimated.std * 0.02 / estimated.sigma_mm, rtol=1e-12)


# --- result.json --------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["lm", "pso"])
def test_the_calibration_record_has_uncertainty_and_predicted_validation(method):
    robot = load_robot("kr10-paper")
    data, val = read_dataset(DATA / "table2-n20-noise10um.csv"), read_dataset(DATA / "table2-n20-noise10um-val.csv")
    problem = Problem.from_dataset(robot, data)
    report, _ = check_dataset(problem, data)
    res = solve(method, problem, rng=np.random.default_rng(0))
    doc = json.loads(json.dumps((record := calibration_record(res, problem, seed=0, identifiability=report, validation=val, truth=data.true_error_table)).to_json(), allow_nan=False))
    unc = doc["uncertainty"]
    assert unc["rank"] == 19 and unc["dof"] == 41 and len(unc["combinations"]) == 19
    for e in unc["combinations"].values():
        assert e["ci95"][0] < e["estimate"] < e["ci95"][1]
    pred = doc["validation"]["predicted"]
    assert pred["noise_mm"] == 0.01 and pred["noise_source"] == "validation sidecar"
    assert pred["truth"]["mean_mm"] < pred["mean_mm"]  # the held-out set's own noise adds to the model error
    assert set(doc["parameters"]) == set(problem.names)
    if method == "lm":  # converged: sigma is the noise, the prediction is within the noise of the actual
        assert unc["sigma_mm"] == pytest.approx(0.01, rel=0.25)
        assert pred["mean_mm"] == pytest.approx(doc["validation"]["mean_mm"], rel=0.2)
        assert "predicted" in format_summary(record) and "dd2 + dd3" in format_summary(record)
    else:  # a swarm's residual carries its misfit, and the uncertainty says so
        assert unc["sigma_mm"] > 1.5 * 0.01


@pytest.mark.parametrize("n", [0, 1])
def test_no_or_one_pose_reports_no_degrees_of_freedom(paper, n):
    problem = Problem.from_dataset(paper, Dataset(np.zeros((n, 6)), np.full((n, 3), 500.0)))
    unc = parameter_uncertainty(problem, np.zeros(24))
    doc = _json(unc)
    assert doc["rank"] == 3 * n and doc["sigma_mm"] is None and "no residual degrees of freedom" in doc["notes"][0]
    assert unc.predict(np.zeros((4, 3, 24)))["mean_mm"] is None


def test_intervals_after_a_swarm_are_evaluated_at_a_least_squares_optimum_and_cover_the_truth(paper):
    """Issue 17: after pso-aco the covariance was evaluated where the swarm stopped (5 of 19 printed
    95 % intervals excluded the truth). Now at a least-squares polish of the swarm's answer; the answer stays
    the result. Coverage over 6 seeds x 19 identifiable quantities (114 intervals) against each pose
    set's noise-free LM fit (the truth as the identifiable quantities express it, without the
    linearisation bias of the dependent parameters held at zero): nominal 0.95, binomial sd 0.02."""
    from calsim.optim.calibration import calibrate

    table = make_error_table("table2", 6)
    covered_polish = covered_stop = total = 0
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        q = sample_poses(VirtualTracker(paper, np.zeros((6, 4))), 20, rng)
        clean = VirtualTracker(paper, table).true_positions(np.radians(q))
        problem0 = Problem.from_dataset(paper, Dataset(q, clean))
        reference = parameter_uncertainty(problem0, LM.solve(problem0).x).quantity_values()
        cal = calibrate(paper, Dataset(q, clean + SIGMA * rng.standard_normal(clean.shape)), method="pso-aco", seed=seed)
        assert cal.record.parameters == dict(zip(cal.problem.names, cal.result.x.tolist()))  # the swarm's answer is the result
        assert cal.record.uncertainty["evaluated_at"]["polish_fitness_mm"] < cal.result.fun  # the gap is stated
        for unc in (cal.uncertainty, parameter_uncertainty(cal.problem, cal.result.x)):
            inside = int(np.sum(np.abs(unc.quantity_values() - reference) <= unc.t_factor * unc.quantity_std()))
            if unc is cal.uncertainty:
                covered_polish += inside
                total += len(reference)
            else:
                covered_stop += inside
    assert total == 114
    assert 0.89 <= covered_polish / total <= 1.0  # measured 0.956
    assert covered_stop / total < 0.85  # where the swarm stopped: measured 0.78, the defect this fixes


def test_least_squares_methods_keep_their_own_point_for_the_intervals(paper):
    from calsim.optim.calibration import calibrate

    cal = calibrate(paper, read_dataset(DATA / "table2-n20-noise10um.csv"), method="lm")
    assert "evaluated_at" not in cal.record.uncertainty
    assert np.array_equal(cal.uncertainty.x, cal.result.x)


def test_the_polish_lands_on_the_least_squares_optimum_lm_finds(paper):
    from calsim.optim.covariance_point import gauss_newton

    problem = Problem.from_dataset(paper, read_dataset(DATA / "table2-n20-noise10um.csv"))
    swarm = solve("pso", problem, rng=np.random.default_rng(0))
    polished, evaluations = gauss_newton(problem, swarm.x)
    lm = LM.solve(problem).x
    _, quantities = basis_and_quantities(problem)
    gaps = [abs(c @ (polished - lm)) for _, c in quantities]
    assert max(gaps) < 1e-7 and evaluations < 20  # mm or rad; LM's own tolerance is 1e-12 relative
    assert problem.position_errors(polished).sum() < 0.6 * swarm.fun  # the swarm had stopped short
