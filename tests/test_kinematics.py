"""Kinematics against hand-computed DH products, finite differences, MuJoCo and the URDF chain."""

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.models.error_sets import make_error_table
from calsim.models.robot import load_robot
from calsim.sim.tracker import VirtualTracker

OFF_AXIS = (30.0, 20.0, 100.0)


def deg(*values):
    return np.radians(np.array(values, dtype=float))[None, :]


# Worked by hand from Table 1: at q = 0 the lower arm points along +x, the forearm hangs down
# (z3 = -z0), and the flange axis points down; frame 6 has x6 = x0, y6 = -y0, z6 = -z0.
@pytest.mark.parametrize(
    "q, tool, expected",
    [
        (deg(0, 0, 0, 0, 0, 0), (0, 0, 0), (780.0, 0.0, -370.0)),
        (deg(90, 0, 0, 0, 0, 0), (0, 0, 0), (0.0, 780.0, -370.0)),
        (deg(0, -90, 90, 0, 0, 0), (0, 0, 0), (170.0, 0.0, 240.0)),
        (deg(0, 0, 0, 0, 0, 0), OFF_AXIS, (810.0, -20.0, -470.0)),
    ],
)
def test_paper_preset_matches_hand_computed_dh_products(q, tool, expected):
    robot = load_robot("kr10-paper").with_tool(tool)
    got = K.positions(robot, np.zeros(24), q)[0]
    np.testing.assert_allclose(got, expected, atol=1e-9)


def test_single_error_moves_the_flange_as_the_dh_product_says():
    robot = load_robot("kr10-paper")
    errors = np.zeros(24)
    errors[3] = 1.0  # dd1: the whole arm rises 1 mm
    errors[2] = 0.01  # dtheta1: and turns 0.01 rad about z0
    got = K.positions(robot, errors, deg(0, 0, 0, 0, 0, 0))[0]
    c, s = np.cos(0.01), np.sin(0.01)
    np.testing.assert_allclose(got, (780 * c, 780 * s, -369.0), atol=1e-9)


def test_kuka_home_position_of_the_real_arm():
    # KUKA home A2 = -90, A3 = +90: lower arm up, forearm forward, flange 80 mm past A5.
    robot = load_robot("kr10r1420")
    got = K.positions(robot, np.zeros(24), deg(0, -90, 90, 0, 0, 0))[0]
    np.testing.assert_allclose(got, (150 + 660 + 80, 0.0, 450 + 610 + 20), atol=1e-9)


def _rot(axis, angle):
    axis = np.asarray(axis, dtype=float)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


# ROS-Industrial kuka_kr10_support, kr10r1420: joint origins (mm) and axes, in KUKA axis angles.
URDF_CHAIN = [
    ((0, 0, 450), (0, 0, -1)),
    ((150, 0, 0), (0, 1, 0)),
    ((610, 0, 0), (0, 1, 0)),
    ((0, 0, 20), (-1, 0, 0)),
    ((660, 0, 0), (0, 1, 0)),
    ((80, 0, 0), (-1, 0, 0)),
]


def test_kuka_axis_mapping_matches_the_urdf_chain(rng):
    robot = load_robot("kr10r1420")
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (200, 6))
    expected = []
    for row in q:
        rot, pos = np.eye(3), np.zeros(3)
        for (origin, axis), angle in zip(URDF_CHAIN, row):
            pos = pos + rot @ np.array(origin, dtype=float)
            rot = rot @ _rot(axis, angle)
        expected.append(pos)
    np.testing.assert_allclose(K.positions(robot, np.zeros(24), q), expected, atol=1e-9)


def test_batched_element_equals_single_call(rng):
    robot = load_robot("kr10-paper").with_tool(OFF_AXIS)
    errors = rng.uniform(-0.05, 0.05, (7, 24))
    q = rng.uniform(-3, 3, (11, 6))
    batch = K.positions(robot, errors, q)
    assert batch.shape == (7, 11, 3)
    for i in (0, 3, 6):
        for j in (0, 5, 10):
            assert np.array_equal(batch[i, j], K.positions(robot, errors[i], q[j : j + 1])[0])


def test_fast_positions_equal_the_4x4_frame_product(rng):
    robot = load_robot("kr10r1420").with_tool(OFF_AXIS)
    errors = rng.uniform(-0.05, 0.05, 24)
    q = rng.uniform(-3, 3, (50, 6))
    f = K.frames(robot, errors, q)
    expected = np.einsum("nij,j->ni", f[:, -1, :3, :3], robot.tool) + f[:, -1, :3, 3]
    np.testing.assert_allclose(K.positions(robot, errors, q), expected, atol=1e-9)


def test_eq1_fitness_is_the_sum_of_position_error_norms(rng):
    robot = load_robot("kr10-paper")
    poses = K.prepare_poses(robot, rng.uniform(-2, 2, (20, 6)))
    measured = rng.normal(size=(20, 3)) * 500
    errors = rng.uniform(-0.05, 0.05, (5, 24))
    pred = K.positions(robot, errors, poses)
    norms = np.linalg.norm(pred - measured, axis=2)
    np.testing.assert_allclose(K.distance_sum(robot, errors, poses, measured), norms.sum(1), rtol=1e-13)
    np.testing.assert_allclose(K.squared_sum(robot, errors, poses, measured), (norms**2).sum(1), rtol=1e-12)


@pytest.mark.parametrize("name", ["kr10-paper", "kr10r1420"])
def test_jacobian_matches_central_differences(name, rng):
    robot = load_robot(name).with_tool(OFF_AXIS)
    errors = rng.uniform(-0.05, 0.05, 24)
    q = rng.uniform(-2, 2, (15, 6))
    jac = K.jacobian(robot, errors, q)
    h = 1e-6
    numeric = np.stack(
        [(K.positions(robot, errors + h * e, q) - K.positions(robot, errors - h * e, q)) / (2 * h) for e in np.eye(24)],
        axis=-1,
    )
    np.testing.assert_allclose(jac, numeric, atol=2e-6 * np.abs(numeric).max())


@pytest.mark.parametrize("name", ["kr10-paper", "kr10r1420"])
@pytest.mark.parametrize("tool", [(0.0, 0.0, 0.0), OFF_AXIS])
def test_numpy_kinematics_equals_mujoco_site_positions(name, tool):
    robot = load_robot(name).with_tool(tool)
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(10):
        table = make_error_table("random", 6, rng=rng)
        q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (1000, 6))
        mujoco_points = VirtualTracker(robot, table).true_positions(q)
        worst = max(worst, np.abs(K.positions(robot, table.reshape(-1), q) - mujoco_points).max())
    assert worst <= 1e-6


def test_any_joint_count_matches_mujoco(tmp_path, rng):
    from calsim.models.robot import parse_robot

    text = "name = 'planar3'\n" + "".join(
        f"[[joint]]\na_mm = {a}\nalpha_deg = {al}\nd_mm = {d}\ntheta_offset_deg = 10.0\nmin_deg = -90\nmax_deg = 90\n"
        for a, al, d in [(300.0, 90.0, 400.0), (250.0, 0.0, 0.0), (100.0, -45.0, 50.0)]
    ) + "[tool]\noffset_mm = [5.0, -3.0, 20.0]\n"
    robot = parse_robot(text)
    table = rng.uniform(-0.05, 0.05, (3, 4))
    q = rng.uniform(-1.5, 1.5, (200, 3))
    got = K.positions(robot, table.reshape(-1), q)
    np.testing.assert_allclose(got, VirtualTracker(robot, table).true_positions(q), atol=1e-6)
