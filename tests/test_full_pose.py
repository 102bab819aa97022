"""Full-pose measurements (issue 28 item 3): orientation columns, the whitened residual, the probe frame.

References are independent of optim/full_pose.py: scipy's Rotation for rotation vectors and Euler
angles, hand-written standard DH products (docs/design.md) for the predicted flange, central
differences for the Jacobian, MuJoCo's world (sim/) for the simulated campaign.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from calsim.files.exceptions import InputError
from calsim.models.dataset import Dataset
from calsim.models.orientation_columns import FullPose, OrientationColumns, check_convention
from calsim.models.robot import load_robot
from calsim.models.world import World
from calsim.optim import calibrate
from calsim.optim.full_pose import euler_rates
from calsim.optim.misfit import misfit_test
from calsim.optim.problem import Problem
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

ROBOT = load_robot("kr10-paper")


def dh_flange(robot, q_rad):
    """(N, 3, 3) flange rotations by the standard DH product Rz(theta) Tz(d) Tx(a) Rx(alpha), written out here."""
    out = []
    for q_row in q_rad:
        rot = robot.base[:3, :3].copy()
        for i, joint in enumerate(robot.joints):
            theta = joint.theta_offset_rad + joint.sign * q_row[i]
            rz = Rotation.from_euler("z", theta).as_matrix()
            rx = Rotation.from_euler("x", joint.alpha_rad).as_matrix()
            rot = rot @ rz @ rx
        out.append(rot)
    return np.array(out)


def random_q(rng, n):
    lo, hi = np.array([j.min_rad for j in ROBOT.joints]), np.array([j.max_rad for j in ROBOT.joints])
    return rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0), (n, ROBOT.n_joints))


def full_pose_dataset(q_rad, points, rotations, convention="XYZ", sigma_mm=0.01, sigma_deg=0.002, rng=None):
    """A Dataset with full-pose rows: Euler angles of ``rotations`` (plus noise when rng is given)."""
    angles = Rotation.from_matrix(rotations).as_euler(convention)
    n = len(q_rad)
    if rng is not None:
        points = points + sigma_mm * rng.standard_normal(points.shape)
        angles = angles + math.radians(sigma_deg) * rng.standard_normal(angles.shape)
    pose = FullPose(angles, convention, np.full((n, 3), sigma_mm), np.full((n, 3), math.radians(sigma_deg)))
    return Dataset(np.degrees(q_rad), points, {}, pose=pose)


def test_dh_flange_reference_matches_the_model():
    """The hand-written DH product is the model's flange (so the next test's reference is sound)."""
    q = random_q(np.random.default_rng(0), 5)
    model_frames = Problem.from_dataset(ROBOT, Dataset(np.degrees(q), np.zeros((5, 3)))).model.frames(np.zeros(24), q)[:, -1, :3, :3]
    np.testing.assert_allclose(dh_flange(ROBOT, q), model_frames, atol=1e-12)


@pytest.mark.parametrize("convention", ["XYZ", "zyx", "ZYZ"])
def test_rotation_residual_matches_scipy_at_random_poses(convention):
    """r_rot = diag(1/sigma) E^-1 log(R_pred M^T): log from scipy, and to first order scipy's own Euler-angle difference / sigma."""
    rng = np.random.default_rng(1)
    q = random_q(rng, 40)
    flange = dh_flange(ROBOT, q)
    tool = Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
    true = flange @ tool
    small = Rotation.from_rotvec(rng.normal(0, 1e-4, (40, 3))).as_matrix()  # the measured frames differ by ~0.006 deg
    measured = small @ true
    data = full_pose_dataset(q, np.zeros((40, 3)), measured, convention, sigma_deg=0.002)
    problem = replace(Problem.from_dataset(ROBOT, data), full_pose=replace(Problem.from_dataset(ROBOT, data).full_pose, tool_rotation=tool))
    rot = problem.residuals(np.zeros(problem.n_params))[120:].reshape(40, 3)
    sigma = math.radians(0.002)
    phi = (Rotation.from_matrix(true) * Rotation.from_matrix(measured).inv()).as_rotvec()
    # E from scipy by central differences of from_euler, not from euler_rates
    angles = Rotation.from_matrix(measured).as_euler(convention)
    h = 1e-6
    rates = np.stack([(Rotation.from_euler(convention, angles + h * e) * Rotation.from_euler(convention, angles - h * e).inv()).as_rotvec() / (2 * h)
                      for e in np.eye(3)], axis=2)
    np.testing.assert_allclose(rates, euler_rates(angles, convention), atol=1e-7)
    np.testing.assert_allclose(rot, np.linalg.solve(rates, phi[:, :, None])[:, :, 0] / sigma, rtol=1e-6, atol=1e-6)
    # first order: the same as the wrapped Euler-angle difference divided by sigma
    diff = np.angle(np.exp(1j * (Rotation.from_matrix(true).as_euler(convention) - angles)))
    np.testing.assert_allclose(rot, diff / sigma, atol=2e-3 * np.abs(diff / sigma).max())


@pytest.mark.parametrize("model,estimate", [("dh", ()), ("dh", ("base", "tool")), ("joint-frames", ("tool",)), ("dh+gravity", ("base", "tool"))])
def test_full_pose_jacobian_matches_central_differences(model, estimate):
    rng = np.random.default_rng(2)
    q = random_q(rng, 12)
    flange = dh_flange(ROBOT, q)
    data = full_pose_dataset(q, rng.normal(0, 500, (12, 3)), flange @ Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix(), rng=rng)
    problem = Problem.from_dataset(ROBOT, data, estimate=estimate, model=model)
    x = rng.normal(0, 1e-3, problem.n_params)
    jac = problem.jacobian(x)
    assert jac.shape == (6 * 12, problem.n_params)
    num = np.empty_like(jac)
    for i in range(problem.n_params):
        e = np.zeros(problem.n_params)
        e[i] = 1e-6
        num[:, i] = (problem.residuals(x + e) - problem.residuals(x - e)) / 2e-6
    np.testing.assert_allclose(jac, num, atol=1e-6 * np.abs(num).max())


def test_probe_turn_block_is_named_after_the_frame_blocks():
    rng = np.random.default_rng(3)
    q = random_q(rng, 10)
    data = full_pose_dataset(q, np.zeros((10, 3)), dh_flange(ROBOT, q))
    problem = Problem.from_dataset(ROBOT, data, estimate=("base", "tool"))
    assert problem.names[-12:] == ["base_x_mm", "base_y_mm", "base_z_mm", "base_rx_rad", "base_ry_rad", "base_rz_rad",
                                   "tool_x_mm", "tool_y_mm", "tool_z_mm", "tool_rx_rad", "tool_ry_rad", "tool_rz_rad"]
    assert not problem.length_mask[-3:].any() and problem.n_residuals == 60


WORLD = World.from_error_table(ROBOT, np.random.default_rng(7).normal(0, 1, (6, 4)) * np.array([0.1, 0.002, 0.002, 0.1]))


def test_orientation_opt_in_leaves_the_simulated_positions_unchanged():
    a = simulate(WORLD, n_poses=8, noise=IsotropicNoise(0.01), seed=5)
    b = simulate(WORLD, n_poses=8, noise=IsotropicNoise(0.01), seed=5, orientation_noise_deg=0.001)
    assert a.pose is None and b.pose is not None
    assert np.array_equal(a.points_mm, b.points_mm) and np.array_equal(a.q_deg, b.q_deg) and a.meta == b.meta


def test_simulated_full_pose_campaign_reaches_the_noise_floor():
    """MuJoCo's arm measured as a 6-DoF probe; the full-pose LM fit's held-out error is what its covariance predicts,
    far below the nominal arm's, and the misfit test finds the stated noise."""
    ident = simulate(WORLD, n_poses=40, noise=IsotropicNoise(0.01), seed=11, orientation_noise_deg=0.001)
    held = simulate(WORLD, n_poses=200, noise=IsotropicNoise(0.01), seed=12, orientation_noise_deg=0.001)
    cal = calibrate(ROBOT, ident, method="lm", estimate=("base", "tool"), validation=held)
    val = cal.record.validation
    nominal = Problem.from_dataset(ROBOT, held, estimate=("base", "tool"))
    assert val.rms_mm < 0.05 * np.sqrt(np.mean(nominal.position_errors(np.zeros(nominal.n_params)) ** 2))
    predicted = val.predicted_at_stated_sigma.rms_mm  # parameter covariance at the stated noise plus the held-out noise
    assert 0.8 * predicted < val.rms_mm < 1.25 * predicted
    assert val.rot_rms_deg < 3 * 0.001 * math.sqrt(3)  # the angle noise is 0.001 deg per Euler angle
    assert cal.record.misfit["tested"] and cal.record.misfit["p_value"] > 0.01
    assert 0.85 < cal.record.misfit["sigma_ratio"] < 1.15


def _model_campaign(rng, n, sigma_mm, sigma_deg):
    """Exact full-pose rows of a DH-error arm (the model's own kinematics) plus Gaussian noise on the six numbers."""
    q = random_q(rng, n)
    probe = Problem.from_dataset(ROBOT, full_pose_dataset(q, np.zeros((n, 3)), dh_flange(ROBOT, q)))
    x = np.zeros(probe.n_params)
    x[:24] = WORLD.dh_errors.reshape(-1)
    rot = probe.predicted_rotations(x)
    return full_pose_dataset(q, probe.predict(x), rot, sigma_mm=sigma_mm, sigma_deg=sigma_deg, rng=rng)


@pytest.mark.slow
def test_misfit_p_value_is_uniform_under_the_stated_weights():
    """The chi-square p of a correct model with correctly stated (unequal) position and angle noise is uniform."""
    rng = np.random.default_rng(21)
    p = []
    for _ in range(60):
        data = _model_campaign(rng, 12, 0.02, 0.005)
        problem = Problem.from_dataset(ROBOT, data, estimate=("tool",))
        cal = calibrate(ROBOT, data, method="lm", estimate=("tool",))
        p.append(misfit_test(problem, cal.result.x, cal.uncertainty.basis, None).p_value)
    assert stats.kstest(p, "uniform").pvalue > 0.01
    assert 0.3 < np.mean(p) < 0.7


def test_misfit_p_value_is_not_extreme_under_the_stated_weights_cheap():
    """The cheap version: a few replicates, none flagged, and a noise stated 3x too small is flagged every time."""
    rng = np.random.default_rng(22)
    right, wrong = [], []
    for _ in range(6):
        data = _model_campaign(rng, 12, 0.02, 0.005)
        cal = calibrate(ROBOT, data, method="lm", estimate=("tool",))
        right.append(cal.record.misfit["p_value"])
        pose = data.pose
        small = replace(data, pose=replace(pose, sigma_mm=pose.sigma_mm / 3, sigma_rad=pose.sigma_rad / 3))
        wrong.append(calibrate(ROBOT, small, method="lm", estimate=("tool",)).record.misfit["p_value"])
    assert min(right) > 0.001 and max(wrong) < 1e-6


def test_position_only_problem_keeps_its_rows():
    rng = np.random.default_rng(4)
    q = random_q(rng, 10)
    plain = Dataset(np.degrees(q), rng.normal(0, 500, (10, 3)))
    problem = Problem.from_dataset(ROBOT, plain, estimate=("base", "tool"))
    assert problem.full_pose is None and problem.n_params == 33 and problem.n_residuals == 30
    x = rng.normal(0, 1e-3, 33)
    np.testing.assert_array_equal(problem.position_jacobian(x).reshape(30, -1), problem.jacobian(x))


# ---------------------------------------------------------------- the command line


def test_unknown_convention_is_refused():
    for bad in ("XYX1", "xyZ", "XXY", "abc"):
        with pytest.raises(InputError, match="unknown orientation convention"):
            check_convention(bad)
    assert check_convention("ZYZ") == "ZYZ"


@pytest.fixture
def tracker_files(tmp_path):
    """A simulated full-pose campaign written as the UR10 files name their columns (base frame, one sidecar-free CSV)."""
    data = simulate(WORLD, n_poses=30, noise=IsotropicNoise(0.01), seed=31, orientation_noise_deg=0.001)
    deg = np.degrees(data.pose.angles_rad)
    cols = ["q1_deg", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg", "measurement_x", "measurement_y", "measurement_z",
            "measurement_rx", "measurement_ry", "measurement_rz", "std_x", "std_y", "std_z", "std_rx", "std_ry", "std_rz"]
    rows = np.column_stack([data.q_deg, data.points_mm, deg, np.full((30, 3), 0.01), np.full((30, 3), 0.001)])

    def write(name, table, header=cols):
        path = tmp_path / name
        path.write_text(",".join(header) + "\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in table) + "\n")
        return path

    return tmp_path, write, rows, cols


POINTS = ["--point-columns", "measurement_x,measurement_y,measurement_z"]
ANGLES = ["--orientation-columns", "measurement_rx,measurement_ry,measurement_rz"]
SIGMAS = ["--sigma-columns", "std_x,std_y,std_z,std_rx,std_ry,std_rz"]


def test_calibrate_full_pose_writes_rot_rms_deg(cli, tracker_files):
    folder, write, rows, cols = tracker_files
    data, held = write("m.csv", rows[:20]), write("v.csv", rows[20:])
    out = folder / "r.json"
    res = cli("calibrate", data, "--validate", held, *POINTS, *ANGLES, *SIGMAS, "--estimate", "base,tool", "--method", "lm", "--quiet", "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    assert list(doc["validation"])[:5] == ["n", "mean_mm", "rms_mm", "rot_rms_deg", "max_mm"]
    assert doc["validation"]["rot_rms_deg"] < 0.01
    assert doc["columns"]["orientation"] == ["measurement_rx", "measurement_ry", "measurement_rz"]
    assert doc["parameters"].keys() >= {"tool_rx_rad", "tool_ry_rad", "tool_rz_rad"}
    turn = np.array(doc["frames"]["tool"]["probe_rotation"])
    np.testing.assert_allclose(turn @ turn.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("change,options,expected", [
    ("drop_rz", [*ANGLES, *SIGMAS], "no column measurement_rz"),
    ("zero_sigma", [*ANGLES, *SIGMAS], "a standard deviation must be above 0"),
    (None, [*ANGLES, *SIGMAS, "--orientation-convention", "XQZ"], "unknown orientation convention"),
    (None, [*ANGLES], "give --sigma-columns"),
    (None, [*ANGLES, *SIGMAS, "--orientation-units", "grad"], "unknown orientation unit"),
    (None, [*SIGMAS], "name the angles with --orientation-columns"),
    (None, [*ANGLES, *SIGMAS, "--model", "auto"], "work with a named --model"),
])
def test_bad_full_pose_input_is_one_line_and_writes_nothing(cli, tracker_files, change, options, expected):
    from audit_support import assert_clean_refusal

    folder, write, rows, cols = tracker_files
    rows = rows.copy()
    if change == "drop_rz":
        keep = [i for i, c in enumerate(cols) if c != "measurement_rz"]
        data = write("m.csv", rows[:, keep], [cols[i] for i in keep])
    else:
        if change == "zero_sigma":
            rows[4, cols.index("std_ry")] = 0.0
        data = write("m.csv", rows)
    before = sorted(p.name for p in folder.iterdir())
    res = cli("calibrate", data, *POINTS, *options, "--estimate", "tool", "--method", "lm", "--quiet", "--out", folder / "r.json")
    assert_clean_refusal(res, expected)
    assert sorted(p.name for p in folder.iterdir()) == before


def test_orientation_columns_parse_keeps_position_only_files_position_only():
    assert OrientationColumns.parse(None) is None


def test_stated_orientation_noise_is_per_rotation_axis_even_near_gimbal_lock():
    """A stated sigma whitens the rotation vector itself (|r| = angle / sigma), whatever the Euler angles;
    per-Euler-angle sigmas at gimbal lock cannot whiten the frame and are refused."""
    rng = np.random.default_rng(5)
    q = random_q(rng, 6)
    flange = dh_flange(ROBOT, q)
    measured = Rotation.from_euler("XYZ", [[10.0, 89.99, 30.0]] * 6, degrees=True).as_matrix()
    spec = OrientationColumns.parse("a,b,c", "XYZ", "deg", None, 0.02, 0.01)
    values = np.column_stack([Rotation.from_matrix(measured).as_euler("XYZ", degrees=True)])
    from calsim.models.orientation_columns import full_pose

    pose = full_pose(values, spec, 1.0, "m.csv")
    assert not pose.per_angle
    data = Dataset(np.degrees(q), np.zeros((6, 3)), {}, pose=pose)
    problem = Problem.from_dataset(ROBOT, data)
    tool = problem.full_pose.tool_rotation
    rot = problem.residuals(np.zeros(problem.n_params))[18:].reshape(6, 3)
    angle = np.linalg.norm((Rotation.from_matrix(flange @ tool) * Rotation.from_matrix(measured).inv()).as_rotvec(), axis=1)
    np.testing.assert_allclose(np.linalg.norm(rot, axis=1), angle / math.radians(0.01), rtol=1e-9)
    locked = FullPose(np.radians([[10.0, 90.0, 30.0]] * 6), "XYZ", np.full((6, 3), 0.02), np.full((6, 3), 1e-4))
    with pytest.raises(InputError, match="gimbal lock"):
        Problem.from_dataset(ROBOT, Dataset(np.degrees(q), np.zeros((6, 3)), {}, pose=locked))


def test_frame_owners_reads_the_positions_of_full_pose_rows():
    """The plausibility test of a large value (optim/plausibility.py) on a full-pose problem: a shift of the
    probe along the flange z (dd6 with the tool point estimated as well) is the tool length, as on position rows."""
    from calsim.optim.plausibility import frame_owners

    rng = np.random.default_rng(5)
    q = random_q(rng, 15)
    data = full_pose_dataset(q, rng.normal(0, 500, (15, 3)), dh_flange(ROBOT, q), rng=rng)
    full = Problem.from_dataset(ROBOT, data, estimate=("base",))
    points_only = Problem.from_dataset(ROBOT, Dataset(data.q_deg, data.points_mm, {}), estimate=("base",))
    dd6 = full.names.index("dd6")
    x = np.zeros(full.n_params)
    assert frame_owners(full, x, [dd6]) == frame_owners(points_only, np.zeros(points_only.n_params), [dd6]) == {dd6: ("the tool length", "tool")}
