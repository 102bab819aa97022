"""Non-geometric joint effects in the simulator: gravity sag of an elastic arm, encoders, backlash."""

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.models.error_sets import make_error_table
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.sim.compliance import KR10, Compliance, SagSolver
from calsim.sim.joint_effects import JointEffects, apply_backlash, approach_directions, quantise
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

GRAVITY = np.array([0.0, 0.0, -9.81])  # MuJoCo's default, m/s^2


def holding_torque_from_dh(robot, table, compliance, q):
    """(N, J) N m: joint torques that hold the arm against gravity, from the numpy DH frames.

    Independent of MuJoCo: link i's mass sits at the middle of o_{i-1} -> o_i, the payload at its
    centre of mass in the flange frame; joint j turns about sign_j z_{j-1} through o_{j-1}.
    """
    f = K.frames(robot, table.reshape(-1), q)  # (N, J+1, 4, 4), mm
    origins = f[:, :, :3, 3]
    points = [0.5 * (origins[:, i] + origins[:, i + 1]) for i in range(robot.n_joints)]
    masses = list(compliance.link_mass_kg)
    points.append(f[:, -1, :3, :3] @ np.array(compliance.payload_com_mm) + origins[:, -1])
    masses.append(compliance.payload_kg)
    torque = np.zeros((len(q), robot.n_joints))
    for j in range(robot.n_joints):
        axis = robot.signs[j] * f[:, j, :3, 2]
        for body in range(j, len(points)):  # bodies moved by joint j: links j+1.. and the payload
            moment = np.cross(points[body] - origins[:, j], masses[body] * GRAVITY) * 1e-3  # N m
            torque[:, j] -= np.sum(moment * axis, axis=1)
    return torque


@pytest.mark.parametrize("name", ["kr10-paper", "kr10r1420"])
def test_mujoco_gravity_torque_equals_the_hand_computed_one(name, rng):
    robot = load_robot(name)
    table = make_error_table("random", 6, rng=rng, length_mm=0.25, angle_rad=0.01)
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (50, 6))
    got = SagSolver(robot, table, KR10).gravity_torque(q)
    want = holding_torque_from_dh(robot, table, KR10, q)
    assert np.abs(want[:, 1]).max() > 100.0  # the shoulder carries hundreds of N m: a real check
    np.testing.assert_allclose(got, want, atol=1e-6 * np.abs(want).max())


def test_equilibrium_balances_springs_against_gravity(rng):
    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    q_cmd = rng.uniform(robot.limits[:, 0] + 0.1, robot.limits[:, 1] - 0.1, (20, 6))
    solver = SagSolver(robot, table, KR10)
    q = solver.equilibrium(q_cmd)
    stiffness = np.array(KR10.stiffness_nm_per_rad)
    balance = stiffness * (q - q_cmd) + holding_torque_from_dh(robot, table, KR10, q)
    assert np.abs(balance).max() < 1e-6  # N m, against shoulder torques of hundreds
    assert 1e-5 < np.abs(q - q_cmd).max() < 5e-3  # a sag of a fraction of a milliradian, not zero


def test_sag_lowers_the_arm_and_halves_with_doubled_stiffness(rng):
    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    q_cmd = rng.uniform(robot.limits[:, 0] + 0.1, robot.limits[:, 1] - 0.1, (20, 6))
    stiff = Compliance("stiff", tuple(2 * k for k in KR10.stiffness_nm_per_rad), KR10.link_mass_kg, KR10.payload_kg)
    soft_sag = SagSolver(robot, table, KR10).equilibrium(q_cmd) - q_cmd
    stiff_sag = SagSolver(robot, table, stiff).equilibrium(q_cmd) - q_cmd
    moving = np.abs(soft_sag) > 1e-6
    np.testing.assert_allclose(stiff_sag[moving] / soft_sag[moving], 0.5, rtol=0.02)
    # the payload ends lower than commanded: gravity did work on it
    flange_cmd = K.positions(robot, table.reshape(-1), q_cmd)
    flange_sag = K.positions(robot, table.reshape(-1), q_cmd + soft_sag)
    assert np.mean(flange_sag[:, 2] < flange_cmd[:, 2]) > 0.9


def test_payload_adds_sag():
    robot = load_robot("kr10-paper")
    table = make_error_table("zero", 6)
    q_cmd = np.radians([[0.0, -30.0, 10.0, 0.0, 40.0, 0.0]])
    sag = {kg: SagSolver(robot, table, KR10.with_payload(kg)).equilibrium(q_cmd) - q_cmd for kg in (0.0, 10.0, 20.0)}
    assert abs(sag[10.0][0, 1]) > abs(sag[0.0][0, 1])
    # linear in the load to first order: the second 10 kg adds what the first did (the sag
    # itself moves the lever arms, a 1e-3 relative effect)
    np.testing.assert_allclose(sag[20.0] - sag[10.0], sag[10.0] - sag[0.0], rtol=5e-3, atol=1e-12)


def test_rigid_effects_reproduce_the_geometric_simulation_bit_for_bit():
    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    plain = simulate(robot, table, 15, noise=IsotropicNoise(0.01), seed=3)
    off = simulate(robot, table, 15, noise=IsotropicNoise(0.01), seed=3, effects=JointEffects())
    assert np.array_equal(plain.q_deg, off.q_deg) and np.array_equal(plain.points_mm, off.points_mm)
    assert "joint_effects" not in off.meta


def test_compliant_arm_records_commanded_angles_and_measures_the_sagged_arm():
    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    plain = simulate(robot, table, 15, noise=IsotropicNoise(0.0), seed=3)
    sagged = simulate(robot, table, 15, noise=IsotropicNoise(0.0), seed=3, effects=JointEffects(compliance=KR10))
    assert np.array_equal(plain.q_deg, sagged.q_deg)  # the encoders still read the commanded angles
    shift = np.linalg.norm(sagged.points_mm - plain.points_mm, axis=1)
    assert 0.05 < shift.mean() < 3.0  # mm: a real sag, of the size a KR10 with 10 kg shows
    link = SagSolver(robot, table, KR10).equilibrium(np.radians(plain.q_deg))
    np.testing.assert_allclose(sagged.points_mm, K.positions(robot, table.reshape(-1), link), atol=1e-6)
    assert sagged.meta["joint_effects"]["compliance"]["payload_kg"] == 10.0


def test_encoder_quantisation_records_grid_angles_within_half_a_step():
    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    step = 0.01
    plain = simulate(robot, table, 30, noise=IsotropicNoise(0.0), seed=4)
    coarse = simulate(robot, table, 30, noise=IsotropicNoise(0.0), seed=4, effects=JointEffects(encoder_step_deg=step))
    np.testing.assert_allclose(coarse.q_deg / step, np.round(coarse.q_deg / step), atol=1e-6)
    assert np.abs(coarse.q_deg - plain.q_deg).max() <= step / 2 + 1e-12
    assert not np.array_equal(coarse.q_deg, plain.q_deg)
    assert np.array_equal(coarse.points_mm, plain.points_mm)  # the arm is where it was; only the record changed
    assert np.array_equal(quantise(plain.q_deg, 0.0), plain.q_deg)


def test_backlash_trails_the_direction_of_approach():
    q = np.array([[10.0, 5.0], [20.0, 5.0], [15.0, -5.0], [15.0, 0.0]])
    # from q = 0: joint 1 moves +, +, -, (still) ; joint 2 moves +, (still), -, +
    np.testing.assert_array_equal(approach_directions(q), [[1, 1], [1, 1], [-1, -1], [-1, 1]])
    np.testing.assert_allclose(apply_backlash(q, 0.2), q - 0.1 * approach_directions(q))
    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    recorded, link = JointEffects(backlash_deg=0.2).realise(robot, table, np.array([[0.0, -40.0, 10.0, 5.0, 30.0, 0.0]]))
    np.testing.assert_allclose(np.degrees(link) - recorded, -0.1 * approach_directions(recorded))


@pytest.mark.parametrize(
    "make",
    [
        lambda: Compliance("bad", (1e5,) * 6, (1.0,) * 6, payload_kg=-1.0),
        lambda: Compliance("bad", (1e5, 0.0, 1e5, 1e5, 1e5, 1e5), (1.0,) * 6),
        lambda: Compliance("bad", (1e5,) * 6, (1.0,) * 5),
        lambda: JointEffects(encoder_step_deg=-0.001),
        lambda: JointEffects(backlash_deg=float("nan")),
        lambda: SagSolver(load_robot("kr10-paper"), np.zeros((6, 4)), Compliance("three", (1e5,) * 3, (1.0,) * 3)),
    ],
)
def test_bad_joint_effects_are_input_errors(make):
    with pytest.raises(InputError):
        make()
