"""Base and tool frame identification: the extended model, its dependencies, the misplaced tracker."""

import json

import numpy as np
import pytest

from calsim.models.dataset import Dataset
from calsim.models.error_sets import make_error_table
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.optim.frames import FrameModel, parse_estimate, rigid_fit, rotation, rotation_angles
from calsim.optim.identifiability import analyse
from calsim.optim.local import LevenbergMarquardt
from calsim.optim.problem import Problem
from calsim.optim.registry import solve
from calsim.optim.report import calibration_record, check_dataset
from calsim.sim.noise import IsotropicNoise
from calsim.sim.poses import sample_poses
from calsim.sim.campaign import campaign_rngs
from calsim.sim.tracker import TrackerPlacement, VirtualTracker, perturbed_placement, registration_error

OFF_AXIS = (30.0, 20.0, 100.0)
ASSUMED = TrackerPlacement((2535.0, 1521.0, 507.0), (0.0, 0.0, -149.04))  # 3.0 m from the base
LM = LevenbergMarquardt()


@pytest.fixture(scope="module")
def arm():
    return load_robot("kr10-paper").with_tool(OFF_AXIS)


def poses(robot, n, seed):
    return sample_poses(VirtualTracker(robot, np.zeros((6, 4))), n, np.random.default_rng(seed))


def fd_jacobian(problem, x, step=1e-6):
    """(3N, P) central differences of the problem's predictions: independent of FrameModel.jacobian."""
    cols = [(problem.predict(x + step * e) - problem.predict(x - step * e)).reshape(-1) / (2 * step) for e in np.eye(problem.n_params)]
    return np.stack(cols, axis=1)


def test_parse_estimate_accepts_blocks_in_any_order_and_rejects_others():
    assert parse_estimate("tool, base") == ("base", "tool") and parse_estimate("none") == () and parse_estimate(None) == ()
    with pytest.raises(InputError, match="cannot estimate wrist"):
        parse_estimate("base,wrist")


def test_rotation_angles_invert_rotation_and_rigid_fit_recovers_a_transform(rng):
    r = np.array([0.3, -0.7, 2.5])
    np.testing.assert_allclose(rotation_angles(rotation(r)), r, atol=1e-12)
    pts = rng.uniform(-1000, 1000, (30, 3))
    rot, t = rotation(np.array([1.0, 0.4, -2.0])), np.array([3000.0, -200.0, 50.0])
    fit_rot, fit_t = rigid_fit(pts, pts @ rot.T + t)
    np.testing.assert_allclose(fit_rot, rot, atol=1e-12)
    np.testing.assert_allclose(fit_t, t, atol=1e-9)
    same = np.tile([1.0, 2.0, 3.0], (5, 1))  # no rotation information: identity and the shift
    fit_rot, fit_t = rigid_fit(same, same + 10.0)
    assert np.array_equal(fit_rot, np.eye(3)) and np.allclose(fit_t, 10.0)


@pytest.mark.parametrize("estimate", [("base",), ("tool",), ("base", "tool")])
def test_frame_jacobian_matches_finite_differences(arm, rng, estimate):
    q = poses(arm, 10, 1)
    data = Dataset(q, np.zeros((10, 3)))
    problem = Problem.from_dataset(arm, data, estimate=estimate)
    prior = FrameModel(base="base" in estimate, tool="tool" in estimate, prior_rotation=rotation(np.array([0.2, -0.1, 2.6])), prior_translation_mm=np.array([2500.0, 1500.0, 500.0]))
    for model in (problem, Problem(arm, problem.poses, problem.measured, problem.free, problem.lower, problem.upper, prior)):
        x = rng.normal(size=model.n_params) * np.where(model.length_mask, 0.5, 0.01)
        np.testing.assert_allclose(model.jacobian(x), fd_jacobian(model, x), atol=1e-5)


def test_base_yaw_and_height_merge_with_joint_one_and_the_tool_with_the_last_link(arm):
    problem = Problem.from_dataset(arm, Dataset(poses(arm, 20, 2), np.zeros((20, 3))), estimate=("base", "tool"))
    jac = problem.jacobian(np.zeros(problem.n_params))
    names = problem.names
    assert len(names) == 33 and names[24:] == ["base_x_mm", "base_y_mm", "base_z_mm", "base_rx_rad", "base_ry_rad", "base_rz_rad", "tool_x_mm", "tool_y_mm", "tool_z_mm"]
    col = {n: jac[:, i] for i, n in enumerate(names)}
    np.testing.assert_allclose(col["dtheta1"], col["base_rz_rad"], atol=1e-9)  # docs/design.md: dtheta1 with base yaw
    np.testing.assert_allclose(col["dd1"], col["base_z_mm"], atol=1e-12)  # and dd1 with base z
    report = analyse(jac, names, problem.length_mask)
    assert {"dtheta1 + base_rz_rad", "dd1 + base_z_mm", "dd2 + dd3"} <= set(report.combinations)
    assert any("tool_x_mm" in c and "da6" in c for c in report.combinations)
    # an independent rank: plain SVD of the finite-difference Jacobian, angles per mrad
    fd = fd_jacobian(problem, np.zeros(33)) * np.where(problem.length_mask, 1.0, 1e-3)
    s = np.linalg.svd(fd, compute_uv=False)
    assert report.rank == int(np.sum(s > 1e-7 * s[0])) == 26  # 30 - 3 (position only) - 1 (J2 || J3)
    base_only = Problem.from_dataset(arm, Dataset(poses(arm, 20, 2), np.zeros((20, 3))), estimate=("base",))
    assert analyse(base_only.jacobian(np.zeros(30)), base_only.names, base_only.length_mask).rank == 26


def test_tracker_reports_through_the_assumed_placement(arm, rng):
    true = perturbed_placement(ASSUMED, angle_deg=0.5, offset_mm=1.0, rng=rng)
    turn = ASSUMED.rotation.T @ true.rotation
    assert np.degrees(np.arccos((np.trace(turn) - 1) / 2)) == pytest.approx(0.5, abs=1e-9)
    assert np.linalg.norm(np.subtract(true.position_mm, ASSUMED.position_mm)) == pytest.approx(1.0)
    tracker = VirtualTracker(arm, make_error_table("table2", 6), placement=true, assumed_placement=ASSUMED)
    q = np.radians(poses(arm, 8, 3))
    rot, shift = registration_error(true, ASSUMED)
    np.testing.assert_allclose(tracker.measure(q, rng), tracker.true_positions(q) @ rot.T + shift, atol=1e-8)
    assert np.linalg.norm(shift) > 20.0  # 0.5 deg at 3 m moves the reported points by ~26 mm
    perfect = VirtualTracker(arm, make_error_table("table2", 6), placement=true)
    np.testing.assert_allclose(perfect.measure(q, rng), perfect.true_positions(q), atol=1e-8)


def misplaced_campaign(nominal, seed, n_poses, noise_mm, assumed=ASSUMED, n_val=300):
    """Identification data (noisy) and held-out data (noise-free), a tracker 0.5 deg / 1 mm off where it
    is assumed to be and a target 1 mm off its nominal offset; returns data, held-out, truth (R, t)."""
    rng = np.random.default_rng(seed)
    true = perturbed_placement(ASSUMED, angle_deg=0.5, offset_mm=1.0, rng=rng)
    d = rng.standard_normal(3)
    actual = nominal.with_tool(nominal.tool + d / np.linalg.norm(d))
    table = make_error_table("table2", 6)
    tracker = VirtualTracker(actual, table, placement=true, assumed_placement=assumed, noise=IsotropicNoise(noise_mm))
    pose_rng, noise_rng = campaign_rngs(seed)
    q = sample_poses(tracker, n_poses, pose_rng)
    q_val = sample_poses(tracker, n_val, campaign_rngs(10_000 + seed)[0])
    clean = VirtualTracker(actual, table, placement=true, assumed_placement=assumed)
    data = Dataset(q, tracker.measure(np.radians(q), noise_rng))
    return data, Dataset(q_val, clean.measure(np.radians(q_val), noise_rng)), registration_error(true, assumed)


def independent_floor(problem, x, held_out, sigma, rng, draws=2000):
    """Expected held-out mean error of the linearised least-squares estimate: E|J_v pinv(J) e|, e ~ N(0, sigma^2),
    from finite-difference Jacobians and numpy's pseudo-inverse (column-scaled for the rank decision).

    rcond 1e-5: differencing leaves the exact dependencies at ~1e-8 relative (rounding / step), the
    weakest genuine direction of these pose sets is at ~2e-2; a cut between them gives the rank-26 fit.
    """
    jac = fd_jacobian(problem, x)
    val = fd_jacobian(problem.for_dataset(held_out), x)
    scale = np.linalg.norm(jac, axis=0)
    pinv = np.linalg.pinv(jac / scale, rcond=1e-5) / scale[:, None]
    noise = sigma * rng.standard_normal((draws, jac.shape[0]))
    moved = (noise @ pinv.T @ val.T).reshape(draws, -1, 3)
    return float(np.linalg.norm(moved, axis=2).mean())


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_base_and_tool_identification_recovers_a_misplaced_tracker_to_the_noise_floor(arm):
    # N = 50, sigma = 0.01 mm; the floor is the one of this 26-quantity model (docs/design.md's 0.0057 mm
    # at N = 50 is for the 19 quantities of a known base and a flange-centre target)
    actual, floor, dh_only = [], [], []
    for seed in range(10):
        data, held_out, _ = misplaced_campaign(arm, seed, 50, 0.01)
        problem = Problem.from_dataset(arm, data, estimate=("base", "tool"))
        x = LM.solve(problem).x
        actual.append(problem.for_dataset(held_out).position_errors(x).mean())
        floor.append(independent_floor(problem, x, held_out, 0.01, np.random.default_rng(seed)))
        plain = Problem.from_dataset(arm, data)
        dh_only.append(plain.for_dataset(held_out).position_errors(LM.solve(plain).x).mean())
    assert min(dh_only) > 5.0  # without the frames the misplacement stays in the model: mm, not um
    assert abs(np.mean(actual) / np.mean(floor) - 1) < 0.10
    assert 0.006 < np.mean(floor) < 0.009  # above the 19-quantity floor 0.0057, as more quantities must be


def test_noise_free_frames_identification_is_exact_and_finds_the_base_axis(arm):
    data, held_out, (rot, shift) = misplaced_campaign(arm, 3, 50, 0.0)
    problem = Problem.from_dataset(arm, data, estimate=("base", "tool"))
    x = LM.solve(problem).x
    assert problem.for_dataset(held_out).position_errors(x).max() < 1e-6
    base = problem.frames.describe(arm, x)["base"]
    z_est = np.array(base["rotation"])[:, 2]
    assert np.arccos(min(1.0, z_est @ rot[:, 2])) < 1e-7  # direction of z0 in the measurement frame
    gap = np.array(base["translation_mm"]) - shift
    assert np.linalg.norm(gap - (gap @ rot[:, 2]) * rot[:, 2]) < 1e-5  # position of the z0 axis line


def test_raw_tracker_frame_data_start_from_a_rigid_fit(arm):
    raw = TrackerPlacement((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # no registration at all: tracker coordinates
    data, held_out, (rot, shift) = misplaced_campaign(arm, 4, 40, 0.0, assumed=raw)
    assert np.median(np.linalg.norm(data.points_mm, axis=1)) > 1500  # metres from the base, turned ~150 deg
    problem = Problem.from_dataset(arm, data, estimate=("base", "tool"))
    assert not np.allclose(problem.frames.prior_rotation, np.eye(3))
    x = LM.solve(problem).x
    assert problem.for_dataset(held_out).position_errors(x).max() < 1e-6
    z_est = np.array(problem.frames.describe(arm, x)["base"]["rotation"])[:, 2]
    assert np.arccos(min(1.0, z_est @ rot[:, 2])) < 1e-7


def test_the_calibration_record_reports_frames_and_validates_with_them(arm):
    data, held_out, _ = misplaced_campaign(arm, 5, 50, 0.01, n_val=100)
    problem = Problem.from_dataset(arm, data, estimate=("base", "tool"))
    report, _ = check_dataset(problem, data)
    res = solve("lm", problem, rng=np.random.default_rng(0))
    doc = json.loads(json.dumps(calibration_record(res, problem, seed=0, identifiability=report, validation=held_out, truth=make_error_table("table2", 6)).to_json(), allow_nan=False))
    assert doc["identifiability"]["rank"] == 26 and doc["identifiability"]["n_params"] == 33
    assert np.array(doc["error_table"]).shape == (6, 4) and len(doc["parameters"]) == 33
    assert doc["frames"]["estimated"] == ["base", "tool"] and len(doc["frames"]["tool"]["offset_mm"]) == 3
    assert "base_rz_rad" in doc["not_identified"] and "parameter_error" not in doc
    assert doc["validation"]["mean_mm"] < 0.02 and doc["uncertainty"]["rank"] == 26
    assert "dd1 + base_z_mm" in doc["uncertainty"]["combinations"]


def test_swarms_search_the_frame_blocks_inside_their_bounds(arm):
    data, _, _ = misplaced_campaign(arm, 6, 20, 0.01, n_val=1)
    problem = Problem.from_dataset(arm, data, estimate=("base", "tool"))
    res = solve("pso", problem, rng=np.random.default_rng(0))
    assert res.x.shape == (33,) and np.all(res.x >= problem.lower) and np.all(res.x <= problem.upper)
    assert res.fun < float(problem.fitness(np.zeros(33)))
