"""Robot files in modified (Craig) DH, and the stricter robot-file parser."""

import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot, parse_robot
from calsim.optim.idmodels import build_model
from calsim.optim.problem import Problem
from calsim.optim.registry import solve
from test_hayati import rx, rz, trans


def _joint(a, alpha, d, theta=0.0, lo=-170.0, hi=170.0, extra=""):
    return f"[[joint]]\na_mm = {a}\nalpha_deg = {alpha}\nd_mm = {d}\ntheta_offset_deg = {theta}\nmin_deg = {lo}\nmax_deg = {hi}\n{extra}"


# kr10-paper rewritten in Craig's convention: row i holds (a_{i-1}, alpha_{i-1}, theta_i, d_i).
# The standard table ends with a6 = alpha6 = 0, so both place the flange identically.
KR10_MODIFIED = 'name = "kr10-modified"\nconvention = "modified"\n' + "".join(
    _joint(a, al, d, lo=lo, hi=hi)
    for a, al, d, lo, hi in [
        (0.0, 0.0, 450.0, -185, 185),
        (150.0, -90.0, 0.0, -155, 35),
        (610.0, 0.0, 0.0, -130, 154),
        (20.0, -90.0, 660.0, -350, 350),
        (0.0, 90.0, 0.0, -130, 130),
        (0.0, -90.0, 160.0, -350, 350),
    ]
)


def test_convention_is_parsed_and_round_trips():
    arm = parse_robot(KR10_MODIFIED)
    assert arm.convention == "modified" and arm.modified
    assert parse_robot(arm.to_toml()) == arm
    assert load_robot("kr10-paper").convention == "standard"
    with pytest.raises(InputError, match="convention must be one of"):
        parse_robot(KR10_MODIFIED.replace('"modified"', '"craig"'))


def test_modified_target_equals_a_hand_written_product():
    arm = parse_robot(KR10_MODIFIED).with_tool((10.0, 20.0, 30.0))
    err = np.zeros(24)
    err[[0, 5, 10, 15, 19]] = (0.2, -0.001, 0.002, 0.3, -0.1)  # da1, dalpha2, dtheta3, dd4, dd5
    q = np.radians([15.0, -35.0, 25.0, 40.0, -20.0, 70.0])
    h = np.pi / 2
    t1 = rx(0.0) @ trans(0.2, 0, 0) @ rz(q[0]) @ trans(0, 0, 450.0)
    t2 = rx(-h - 0.001) @ trans(150.0, 0, 0) @ rz(q[1]) @ trans(0, 0, 0.0)
    t3 = rx(0.0) @ trans(610.0, 0, 0) @ rz(q[2] + 0.002) @ trans(0, 0, 0.0)
    t4 = rx(-h) @ trans(20.0, 0, 0) @ rz(q[3]) @ trans(0, 0, 660.3)
    t5 = rx(h) @ rz(q[4]) @ trans(0, 0, -0.1)
    t6 = rx(-h) @ rz(q[5]) @ trans(0, 0, 160.0)
    chain = t1 @ t2 @ t3 @ t4 @ t5 @ t6
    expected = (chain @ np.array([10.0, 20.0, 30.0, 1.0]))[:3]
    np.testing.assert_allclose(kinematics.positions(arm, err, q[None])[0], expected, atol=1e-9)
    np.testing.assert_allclose(kinematics.frames(arm, err, q[None])[0, -1], chain, atol=1e-9)
    np.testing.assert_allclose(kinematics.dh_transforms(arm, err, q[None])[0, 1], t2, atol=1e-12)


def test_modified_arm_equals_the_equivalent_standard_arm():
    standard = load_robot("kr10-paper").with_tool((30.0, -20.0, 100.0))
    modified = parse_robot(KR10_MODIFIED).with_tool((30.0, -20.0, 100.0))
    q = np.random.default_rng(0).uniform(standard.limits[:, 0], standard.limits[:, 1], (50, 6))
    zero = np.zeros(24)
    np.testing.assert_allclose(kinematics.positions(modified, zero, q), kinematics.positions(standard, zero, q), atol=1e-9)
    poses = kinematics.prepare_poses(modified, q)
    measured = kinematics.positions(standard, zero, q)
    assert np.all(kinematics.distance_sum(modified, np.zeros((3, 24)), poses, measured) < 1e-8)
    # the flange frames agree too; the intermediate frames differ by convention
    np.testing.assert_allclose(kinematics.frames(modified, zero, q)[:, -1], kinematics.frames(standard, zero, q)[:, -1], atol=1e-9)


@pytest.mark.parametrize("name", ["dh", "joint-frames"])
def test_modified_jacobian_and_lm_recover_the_errors(name):
    arm = parse_robot(KR10_MODIFIED).with_tool((30.0, 20.0, 100.0))
    model = build_model(name, arm)
    rng = np.random.default_rng(1)
    q = rng.uniform(arm.limits[:, 0], arm.limits[:, 1], (40, 6))
    lower, upper = model.default_bounds()
    # small errors: the dependent parameters LM holds at zero then cost only a second-order misfit
    truth = rng.uniform(lower, upper) * 0.1
    jac = model.jacobian(truth, q)
    numeric = np.stack([(model.positions(truth + e, q) - model.positions(truth - e, q)) / 2e-6 for e in np.eye(model.n_params) * 1e-6], axis=-1)
    assert np.all(np.abs(jac - numeric) <= 2e-6 + 1e-7 * np.abs(jac))
    data = Dataset(np.degrees(q), model.positions(truth, np.radians(np.degrees(q))))
    problem = Problem.from_dataset(arm, data, model=name)
    fitted = solve("lm", problem, rng=np.random.default_rng(0))
    assert problem.position_errors(fitted.x).max() < 1e-6


@pytest.mark.parametrize(
    "text, message",
    [
        ("name = 'x'\ncolour = 'red'\n" + _joint(1, 0, 0) * 2, "unknown key"),
        ("name = 'x'\n" + _joint(1, 0, 0) * 2 + "[tool]\noffset_mm = [0, 0, 0]\nmass = 2\n", "unknown key"),
        ("name = 'x'\n" + _joint(1, 0, 0, extra="mass_kg = 3.0\n") + _joint(1, 0, 0), "some joints only"),
        ("name = 'x'\n" + _joint(1, 0, 0, extra="com_mm = [0, 0, 1]\n") * 2, "needs 'mass_kg'"),
        ("name = 'x'\n" + _joint(1, 0, 0, extra="mass_kg = -1\n") * 2, "'mass_kg' must be"),
    ],
)
def test_robot_files_with_unknown_or_bad_keys_are_rejected(text, message):
    with pytest.raises(InputError, match=message):
        parse_robot(text)


def test_masses_and_com_are_read():
    arm = parse_robot("name = 'x'\n" + _joint(100, 0, 0, extra="mass_kg = 3.0\ncom_mm = [1, 2, 3]\n") + _joint(50, 0, 0, extra="mass_kg = 1.5\n"))
    assert arm.has_masses and arm.joints[0].com_mm == (1.0, 2.0, 3.0) and arm.joints[1].com_mm is None
    assert parse_robot(arm.to_toml()) == arm


def test_the_mujoco_world_of_a_modified_dh_arm_is_that_arm():
    """MuJoCo's site positions of a modified-DH robot's world, with errors of every kind,
    against the world's own product of transforms (models/world.py)."""
    import mujoco

    from calsim.models.error_sets import make_world
    from calsim.models.mjcf import TARGET_SITE, build_model

    arm = parse_robot(KR10_MODIFIED).with_tool((30.0, -20.0, 100.0))
    world = make_world("realistic", arm, seed=3)
    model = build_model(world)
    data = mujoco.MjData(model)
    q = np.random.default_rng(4).uniform(arm.limits[:, 0], arm.limits[:, 1], (50, 6))
    expected = world.target_positions(q)
    site = model.site(TARGET_SITE).id
    for row, want in zip(q, expected):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site_xpos[site] * 1e3, want, atol=1e-9)
    # and the same arm written in standard DH measures the same points at zero error
    zero = make_world("zero", arm)
    standard = parse_robot(KR10_MODIFIED).with_tool((30.0, -20.0, 100.0))
    np.testing.assert_allclose(zero.target_positions(q), kinematics.positions(standard, np.zeros(24), q), atol=1e-9)
