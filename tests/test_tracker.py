"""The virtual laser tracker: measurement, noise statistics, pose sampling."""

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.models.error_sets import make_error_table
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot, parse_robot
from calsim.sim.noise import IsotropicNoise, TrackerNoise, sample_noise
from calsim.sim.poses import sample_poses
from calsim.sim.campaign import simulate
from calsim.sim.tracker import TrackerPlacement, VirtualTracker


def test_noise_free_measurement_is_the_actual_arm_position(rng):
    robot = load_robot("kr10-paper").with_tool((30, 20, 100))
    table = make_error_table("table2", 6)
    tracker = VirtualTracker(robot, table, placement=TrackerPlacement((3000.0, -1000.0, 800.0), (5.0, -3.0, 160.0)))
    q = rng.uniform(-2, 2, (50, 6))
    measured = tracker.measure(q, rng)
    np.testing.assert_allclose(measured, K.positions(robot, table.reshape(-1), q), atol=1e-6)


def test_isotropic_noise_has_the_requested_sigma(rng):
    points = rng.uniform(-3000, 3000, (10_000, 3))
    noise = sample_noise(IsotropicNoise(0.01), points, rng)
    assert abs(noise.std() / 0.01 - 1) < 0.05
    assert np.all(np.abs(noise.std(axis=0) / 0.01 - 1) < 0.05)


def test_tracker_noise_is_thin_along_the_sight_line_and_grows_with_range(rng):
    model = TrackerNoise()
    stats = {}
    for range_mm in (1000.0, 10000.0):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        points = np.tile(direction * range_mm, (10_000, 1))
        e = sample_noise(model, points, rng)
        radial = e @ direction
        transverse = e - radial[:, None] * direction
        stats[range_mm] = (radial.std(), np.sqrt((transverse**2).sum(1).mean() / 2))
        want_r, want_t = model.sigmas(points[:1])
        assert abs(stats[range_mm][0] / want_r[0] - 1) < 0.05
        assert abs(stats[range_mm][1] / want_t[0] - 1) < 0.05
    assert stats[10000.0][0] > stats[1000.0][0] and stats[10000.0][1] > stats[1000.0][1]
    assert stats[1000.0][0] < stats[1000.0][1]  # range is measured better than direction
    # AT9xx figures at 1 m: transverse MPE 21 um -> sigma 10.5 um; radial 10.3 um -> 5.15 um
    np.testing.assert_allclose(model.sigmas(np.array([[1000.0, 0, 0]])), [[0.00515], [0.0105]])


def test_noise_free_simulation_is_deterministic_given_the_seed():
    robot = load_robot("kr10-paper")
    a = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=5)
    b = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=5)
    c = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=6)
    assert np.array_equal(a.q_deg, b.q_deg) and np.array_equal(a.points_mm, b.points_mm)
    assert not np.array_equal(a.q_deg, c.q_deg)


def test_noise_does_not_change_the_poses():
    robot = load_robot("kr10-paper")
    clean = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=1)
    noisy = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.01), seed=1)
    assert np.array_equal(clean.q_deg, noisy.q_deg)
    assert 0 < np.abs(clean.points_mm - noisy.points_mm).max() < 0.1


def test_sampled_poses_are_inside_the_margin_and_collision_free(rng):
    robot = load_robot("kr10r1420")
    tracker = VirtualTracker(robot, np.zeros((6, 4)))
    q_deg = sample_poses(tracker, 200, rng, margin_deg=5.0)
    limits = np.degrees(robot.limits)
    assert np.all(q_deg >= limits[:, 0] + 5.0) and np.all(q_deg <= limits[:, 1] - 5.0)
    assert not any(tracker.in_collision(np.radians(row)) for row in q_deg)


def test_collision_check_sees_the_floor():
    # kr10-paper at q = 0: forearm hangs 660 mm down from a 450 mm shoulder, into the floor
    tracker = VirtualTracker(load_robot("kr10-paper"), np.zeros((6, 4)))
    assert tracker.in_collision(np.zeros(6))
    assert not tracker.in_collision(np.radians([0, -90, 0, 0, 0, 0]))  # lower arm up, forearm forward


def test_impossible_pose_request_fails_cleanly(rng):
    # a two-link arm whose only reachable configurations bury the second link in the floor
    text = "name = 'digger'\n" + (
        "[[joint]]\na_mm = 0.0\nalpha_deg = 90.0\nd_mm = 100.0\ntheta_offset_deg = 0.0\nmin_deg = -10\nmax_deg = 10\n"
        "[[joint]]\na_mm = 800.0\nalpha_deg = 0.0\nd_mm = 0.0\ntheta_offset_deg = -90.0\nmin_deg = -10\nmax_deg = 10\n"
    )
    tracker = VirtualTracker(parse_robot(text), np.zeros((2, 4)))
    with pytest.raises(InputError, match="collision-free"):
        sample_poses(tracker, 5, rng, margin_deg=1.0)


def test_table2_pre_calibration_error_is_in_the_seeds_range():
    # The seed reports 10-45 mm absolute error before calibration over its 20 poses.
    robot = load_robot("kr10-paper")
    lows, highs = [], []
    for seed in range(10):
        ds = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=seed)
        err = np.linalg.norm(K.positions(robot, np.zeros(24), ds.q) - ds.points_mm, axis=1)
        lows.append(err.min())
        highs.append(err.max())
    assert 3.0 <= np.median(lows) <= 15.0
    assert 35.0 <= np.median(highs) <= 55.0
