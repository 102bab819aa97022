"""dh-hayati: Hayati's beta on nominally parallel axes, checked against a hand-written product."""

import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot, parse_robot
from calsim.optim.idmodels import build_model, parallel_links
from calsim.optim.problem import Problem
from calsim.optim.registry import solve


def rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def trans(x, y, z):
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def test_kr10_parallel_pair_is_joints_2_and_3():
    assert parallel_links(load_robot("kr10-paper")) == (1,)  # link 2 (0-based 1): alpha2 = 0, axes 2 and 3
    assert load_robot("kr10-paper").dh[1, 1] == 0.0
    model = build_model("dh-hayati", load_robot("kr10r1420"))
    assert model.names[4:8] == ("da2", "dalpha2", "dtheta2", "dbeta2")
    assert "dd2" not in model.names and "dd3" in model.names


def test_hayati_target_equals_a_hand_computed_product():
    robot = load_robot("kr10-paper").with_tool((12.0, -7.0, 95.0))
    model = build_model("dh-hayati", robot)
    x = np.zeros(24)
    x[0:4] = (0.1, -0.002, 0.003, 0.2)  # da1, dalpha1, dtheta1, dd1
    x[4:8] = (-0.05, 0.001, 0.0005, 0.004)  # da2, dalpha2, dtheta2, dbeta2 (4 mrad tilt)
    x[11] = -0.3  # dd3
    q = np.radians([20.0, -40.0, 30.0, 10.0, 50.0, -60.0])
    # KR10 (paper table): a = 150, 610, 20, 0, 0, 0; alpha = -90, 0, -90, 90, -90, 0; d = 450, 0, 0, 660, 0, 160
    h = np.pi / 2
    t1 = rz(q[0] + 0.003) @ trans(0, 0, 450.2) @ trans(150.1, 0, 0) @ rx(-h - 0.002)
    t2 = rz(q[1] + 0.0005) @ trans(0, 0, 0.0) @ trans(609.95, 0, 0) @ rx(0.001) @ ry(0.004)  # d2 nominal (0), beta2
    t3 = rz(q[2]) @ trans(0, 0, -0.3) @ trans(20.0, 0, 0) @ rx(-h)
    t4 = rz(q[3]) @ trans(0, 0, 660.0) @ rx(h)
    t5 = rz(q[4]) @ rx(-h)
    t6 = rz(q[5]) @ trans(0, 0, 160.0)
    expected = (t1 @ t2 @ t3 @ t4 @ t5 @ t6 @ np.array([12.0, -7.0, 95.0, 1.0]))[:3]
    np.testing.assert_allclose(model.positions(x, q[None]), expected[None], atol=1e-9)
    np.testing.assert_allclose(model.frames(x, q[None])[0, 2], t1 @ t2, atol=1e-9)


def test_hayati_fits_a_tilt_of_axis_3_that_dh_cannot():
    """An arm whose axis 3 is tilted by 2 mrad about y2: dh-hayati contains it, dh does not."""
    robot = load_robot("kr10-paper").with_tool((0.0, 0.0, 0.0))
    world = build_model("dh-hayati", robot)
    truth = np.zeros(24)
    truth[7] = 0.002
    rng = np.random.default_rng(5)
    q = rng.uniform(robot.limits[:, 0] * 0.8, robot.limits[:, 1] * 0.8, (60, 6))
    data = Dataset(np.degrees(q), world.positions(truth, np.radians(np.degrees(q))))
    fits = {}
    for name in ("dh", "dh-hayati"):
        problem = Problem.from_dataset(robot, data, model=name)
        fits[name] = problem.position_errors(solve("lm", problem, rng=np.random.default_rng(0)).x).max()
    assert fits["dh-hayati"] < 1e-6
    assert fits["dh"] > 100 * fits["dh-hayati"] and fits["dh"] > 0.01


NO_PARALLEL = """name = "twisted"
[[joint]]
a_mm = 100.0
alpha_deg = 90.0
d_mm = 300.0
theta_offset_deg = 0.0
min_deg = -170
max_deg = 170
[[joint]]
a_mm = 400.0
alpha_deg = -90.0
d_mm = 0.0
theta_offset_deg = 0.0
min_deg = -170
max_deg = 170
[[joint]]
a_mm = 0.0
alpha_deg = 0.0
d_mm = 100.0
theta_offset_deg = 0.0
min_deg = -170
max_deg = 170
"""


def test_hayati_refuses_an_arm_without_parallel_axes():
    arm = parse_robot(NO_PARALLEL)  # alpha = 0 only on the last link: no consecutive pair of joints
    assert parallel_links(arm) == ()
    with pytest.raises(InputError, match="no nominally parallel"):
        build_model("dh-hayati", arm)
    with pytest.raises(InputError, match="modified DH"):
        build_model("dh-hayati", parse_robot('convention = "modified"\n' + NO_PARALLEL))
    assert kinematics.positions(arm, np.zeros(12), np.zeros((1, 3))).shape == (1, 3)


def test_hayati_jacobians_in_one_pass_are_the_separate_jacobians_bit_for_bit():
    """+compliance asks both Jacobians each LM iteration: one pass over the frames, the same numbers."""
    from calsim.optim.idmodels.base import ModelBase

    robot = load_robot("kr10-paper")
    model = build_model("dh-hayati", robot)
    rng = np.random.default_rng(4)
    x = rng.uniform(-0.01, 0.01, model.n_params)
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (9, robot.n_joints))
    both = model.jacobians(x, q)
    assert np.array_equal(both[0], model.jacobian(x, q))
    assert np.array_equal(both[1], ModelBase.joint_jacobian(model, x, q))  # the generic path: joint_axes and target on their own


@pytest.mark.parametrize("name", ["dh", "dh-hayati", "offsets"])
def test_dh_chain_jacobians_equal_the_generic_paths_on_a_pose_set(name):
    from calsim.optim.idmodels.base import ModelBase

    robot = load_robot("kr10-paper")
    model = build_model(name, robot)
    rng = np.random.default_rng(8)
    x = rng.uniform(-0.01, 0.01, model.n_params)
    poses = kinematics.prepare_poses(robot, rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (6, robot.n_joints)))
    for q in (poses, poses.q):
        param, joint = model.jacobians(x, q)
        assert np.array_equal(param, model.jacobian(x, q))
        assert np.array_equal(joint, ModelBase.joint_jacobian(model, x, q))
