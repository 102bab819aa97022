"""+compliance: the gravity torque against MuJoCo statics, the sag against sim/compliance's solver,
and identification on elastic worlds with matched and mismatched masses."""

import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.error_sets import error_set_rng, make_error_table
from calsim.files.exceptions import InputError
from calsim.models.masses import gravity_torque, mass_model
from calsim.models.robot import load_robot, parse_robot
from calsim.optim.idmodels import build_model
from calsim.optim.idmodels.compliance import C_UNIT
from calsim.optim.problem import Problem
from calsim.optim.registry import solve
from calsim.optim.uncertainty import parameter_uncertainty
from calsim.sim.compliance import KR10, SagSolver
from calsim.sim.joint_effects import JointEffects
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

PRESETS = ("kr10-paper", "kr10r1420")


def _q(robot, n, seed):
    return np.random.default_rng(seed).uniform(robot.limits[:, 0] * 0.6, robot.limits[:, 1] * 0.6, (n, robot.n_joints))


def test_preset_masses_are_the_kr10_compliance_preset():
    for preset in PRESETS:
        assert tuple(j.mass_kg for j in load_robot(preset).joints) == KR10.link_mass_kg


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("payload", [0.0, 10.0])
def test_gravity_torque_equals_mujoco_statics(preset, payload):
    """qfrc_inverse of the MuJoCo arm at rest with slack springs is exactly g(q)."""
    robot = load_robot(preset)
    q = _q(robot, 12, 0)
    masses = mass_model(robot, payload_kg=payload, payload_com_mm=KR10.payload_com_mm)
    mujoco_g = SagSolver(robot, np.zeros((6, 4)), KR10.with_payload(payload)).gravity_torque(q)
    ours = gravity_torque(robot, masses, q)
    assert np.abs(mujoco_g).max() > 100.0  # N m: a real load, not a trivially zero case
    np.testing.assert_allclose(ours, mujoco_g, atol=1e-9 * np.abs(mujoco_g).max())


@pytest.mark.parametrize("preset", PRESETS)
def test_predicted_sag_matches_the_equilibrium_solver(preset):
    """q - c g(q) against the root of k (q_link - q) + g(q_link) = 0: equal to first order in the sag."""
    robot = load_robot(preset)
    model = build_model("dh+compliance", robot, payload_kg=KR10.payload_kg)
    q = _q(robot, 10, 1)
    solver = SagSolver(robot, np.zeros((6, 4)), KR10)
    exact = solver.equilibrium(q)
    x = np.concatenate([np.zeros(24), 1.0 / (np.array(KR10.stiffness_nm_per_rad) * C_UNIT)])
    predicted = model.link_angles(x, q)
    sag = np.abs(q - exact).max()
    assert sag > 2e-4  # rad: the world really sags
    assert np.abs(predicted - exact).max() < 2e-3 * sag  # second order: the sag changes g by ~sag
    # the sign: the model moves the joints the way the solver does
    assert np.all(np.sign(predicted - q)[np.abs(exact - q) > 1e-5] == np.sign(exact - q)[np.abs(exact - q) > 1e-5])
    flange = np.linalg.norm(model.positions(x, q) - kinematics.positions(robot, np.zeros(24), exact), axis=1)
    assert flange.max() < 1e-3 * np.linalg.norm(kinematics.positions(robot, np.zeros(24), q) - kinematics.positions(robot, np.zeros(24), exact), axis=1).max()


def test_compliance_needs_masses():
    text = load_robot("kr10-paper").to_toml()
    bare = parse_robot("\n".join(line for line in text.splitlines() if not line.startswith("mass_kg")))
    assert not bare.has_masses
    with pytest.raises(InputError, match="has no masses"):
        build_model("joint-frames+compliance", bare)
    build_model("joint-frames", bare)  # the geometric model alone needs none


def test_payload_comes_from_the_argument_then_the_sidecar():
    robot = load_robot("kr10-paper")
    meta = {"joint_effects": {"compliance": {"payload_kg": 10.0, "payload_com_mm": [0.0, 0.0, 120.0]}}}
    assert build_model("dh+compliance", robot, meta=meta).masses.payload_com_mm == (0.0, 0.0, 120.0)
    assert build_model("dh+compliance", robot, meta=meta).masses.payload_kg == 10.0
    assert build_model("dh+compliance", robot, meta=meta, payload_kg=3.0).masses.payload_kg == 3.0
    assert build_model("dh+compliance", robot).masses.payload_kg == 0.0
    scaled = build_model("dh+compliance", robot, mass_scale=0.5).masses
    assert scaled.link_mass_kg == tuple(0.5 * m for m in KR10.link_mass_kg)


def _held_out_vs_floor(robot, names, *, mass_scale=1.0, seeds=range(6)):
    """Mean over seeds of the held-out mean error against the true positions, and of each model's
    predicted floor (linearised uncertainty at sigma), on a world of small DH errors + kr10 sag."""
    actual = {n: [] for n in names}
    floor = {n: [] for n in names}
    effects = JointEffects(compliance=KR10)
    for seed in seeds:
        table = make_error_table("random", 6, rng=error_set_rng(seed), length_mm=0.1, angle_rad=0.001)
        ident = simulate(robot, table, 50, noise=IsotropicNoise(0.01), seed=seed, effects=effects)
        truth = simulate(robot, table, 200, noise=IsotropicNoise(0.0), seed=1000 + seed, effects=effects)
        for name in names:
            problem = Problem.from_dataset(robot, ident, model=name, mass_scale=mass_scale)  # payload from the sidecar
            x = solve("lm", problem, rng=np.random.default_rng(0)).x
            held = problem.for_dataset(truth)
            actual[name].append(held.position_errors(x).mean())
            floor[name].append(parameter_uncertainty(problem, x, sigma_mm=0.01).predict(held.jacobian_at(held.poses.q, x))["mean_mm"])
    return {n: float(np.mean(actual[n])) for n in names}, {n: float(np.mean(floor[n])) for n in names}


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_compliance_models_reach_their_floor_on_an_elastic_world():
    robot = load_robot("kr10-paper")
    names = ("dh", "dh+compliance", "dh-hayati+compliance", "joint-frames+compliance")
    actual, floor = _held_out_vs_floor(robot, names)
    for name in names[1:]:
        assert actual[name] <= 1.1 * floor[name], (name, actual[name], floor[name])
    assert actual["dh"] > 20 * floor["dh"]  # the rigid model cannot absorb the sag


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_mismatched_masses_cost_accuracy_but_keep_most_of_the_gain():
    robot = load_robot("kr10-paper")
    matched, floor = _held_out_vs_floor(robot, ("dh", "dh+compliance"), seeds=range(3))
    heavier, _ = _held_out_vs_floor(robot, ("dh+compliance",), mass_scale=1.3, seeds=range(3))
    assert heavier["dh+compliance"] > matched["dh+compliance"]
    assert heavier["dh+compliance"] < 0.1 * matched["dh"]


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_gravity_torque_is_the_gradient_of_the_potential_energy(convention):
    """g_i = dV/dq_i with V = GRAVITY * sum_b m_b z_b(q): an independent check for either convention."""
    from calsim.models.masses import GRAVITY
    from test_modified_dh import KR10_MODIFIED

    robot = load_robot("kr10r1420") if convention == "standard" else parse_robot(KR10_MODIFIED.replace("\n[[joint]]", "\n[[joint]]\nmass_kg = 7.0", 6))
    assert robot.has_masses and robot.convention == convention
    masses = mass_model(robot, payload_kg=6.0, payload_com_mm=(10.0, -20.0, 90.0))

    def potential(q):
        f = kinematics.frames(robot, np.zeros(24), q[None])[0]
        com = [f[i + 1, :3, :3] @ np.array(c) + f[i + 1, :3, 3] for i, c in enumerate(masses.link_com_mm)]
        z = np.array([p[2] for p in com] + [(f[-1, :3, :3] @ np.array(masses.payload_com_mm) + f[-1, :3, 3])[2]]) * 1e-3
        return GRAVITY * float(np.dot(np.append(masses.link_mass_kg, masses.payload_kg), z))

    q = _q(robot, 4, 2)
    numeric = np.array([[(potential(row + e) - potential(row - e)) / 2e-6 for e in np.eye(6) * 1e-6] for row in q])
    ours = gravity_torque(robot, masses, q)
    np.testing.assert_allclose(ours, numeric, atol=1e-6 * np.abs(numeric).max())


@pytest.mark.slow
def test_lumped_gravity_holds_the_sag_of_wrong_masses_without_a_mass_model():
    """+gravity (optim/idmodels/gravity.py) against MuJoCo's sag: link masses 0.7-1.3x the robot file's, payload
    centre 30 mm off. Noise-free, the lumped model leaves only the second-order sag (< 1 um held out) where
    +compliance with the robot file's masses leaves micrometres and no compliance term a third of a millimetre."""
    from dataclasses import replace

    from calsim.models.error_sets import make_world
    from calsim.optim.local import LevenbergMarquardt
    from calsim.sim.campaign import simulate
    from calsim.sim.compliance import KR10
    from calsim.sim.joint_effects import JointEffects
    from calsim.sim.noise import IsotropicNoise

    robot = load_robot("kr10-paper")
    nominal_com = (0.0, 0.0, 100.0)
    masses = tuple(m * f for m, f in zip(KR10.link_mass_kg, (1.3, 0.7, 1.25, 0.8, 1.3, 0.7)))
    effects = JointEffects(compliance=replace(KR10, link_mass_kg=masses, payload_com_mm=(21.2, -21.2, 100.0)))  # 30 mm off
    world = make_world("realistic", robot, seed=0)
    data = simulate(world, n_poses=60, noise=IsotropicNoise(0.0), seed=0, effects=effects)
    held = simulate(world, n_poses=40, noise=IsotropicNoise(0.0), seed=99, effects=effects)
    held_out = {}
    for name in ("joint-frames", "joint-frames+compliance", "joint-frames+gravity"):
        problem = Problem.from_dataset(robot, data, model=build_model(name, robot, payload_kg=10.0, payload_com_mm=nominal_com))
        fit = LevenbergMarquardt().solve(problem)
        held_out[name] = problem.for_dataset(held).position_errors(fit.x).mean()
        if name.endswith("gravity"):
            assert int(fit.identified.sum()) == 53  # 25 geometric + 28 lumped gravity combinations on the KR10
    assert held_out["joint-frames+gravity"] < 1e-3 < held_out["joint-frames+compliance"] < 0.1 < held_out["joint-frames"]
