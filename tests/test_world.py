"""The measuring world: its forward kinematics, its MuJoCo model, its error sets and its sidecar.

References are built here from the convention in docs/world.md with elementary matrices, never
with the code under test:
    target(q) = E(b) · prod_i [DH_i(nominal_i + ddh_i, q_i) · E(p_i)] · [tool; 1]
"""

import json
import math

import mujoco
import numpy as np
import pytest

from calsim.models import error_sets as es
from calsim.models.dataset import read_dataset, write_dataset
from calsim.files.exceptions import InputError
from calsim.models.mjcf import BASE_BODY, TARGET_SITE, build_model, link_name
from calsim.models.robot import load_robot
from calsim.models.world import World, as_world
from calsim.optim.metrics import truth_errors
from calsim.sim.compliance import KR10, SagSolver
from calsim.sim.joint_effects import JointEffects
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate
from calsim.sim.tracker import VirtualTracker

PRESETS = ["kr10-paper", "kr10r1420"]
OFF_AXIS_TOOL = (30.0, 20.0, 100.0)


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x, y, z):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def place(p):
    return trans(*p[:3]) @ rot_z(p[5]) @ rot_y(p[4]) @ rot_x(p[3])


def reference_frames(robot, dh_errors, base, placements, q_row):
    """[frame 0, ..., frame J] (4x4, mm) for one pose, one matrix product at a time."""
    frames = [place(base)]
    for i, joint in enumerate(robot.joints):
        da, dalpha, dtheta, dd = dh_errors[i]
        link = (
            rot_z(joint.theta_offset_rad + dtheta + joint.sign * q_row[i])
            @ trans(0, 0, joint.d_mm + dd)
            @ trans(joint.a_mm + da, 0, 0)
            @ rot_x(joint.alpha_rad + dalpha)
        )
        frames.append(frames[-1] @ link @ place(placements[i]))
    return frames


def reference_target(world, q_row):
    flange = reference_frames(world.robot, world.dh_errors, world.base, world.placements, q_row)[-1]
    return (flange @ np.append(world.robot.tool, 1.0))[:3]


def worlds(robot):
    """A world of each kind on this robot: table2, random, realistic, and a hand-made one with large errors."""
    rng = np.random.default_rng(5)
    large = World(robot, rng.uniform(-0.5, 0.5, (6, 4)), rng.uniform(-0.2, 0.2, 6) * [100, 100, 100, 1, 1, 1], rng.uniform(-0.2, 0.2, (6, 6)) * [100, 100, 100, 1, 1, 1])
    return {
        "table2": es.make_world("table2", robot),
        "random": es.make_world("random", robot, seed=3),
        "realistic": es.make_world("realistic", robot, seed=3),
        "large": large,  # tens of mm and ~0.2 rad: convention errors cannot hide behind small numbers
    }


def random_q(robot, n, seed):
    return np.random.default_rng(seed).uniform(robot.limits[:, 0], robot.limits[:, 1], (n, robot.n_joints))


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("tool", [None, OFF_AXIS_TOOL])
def test_world_kinematics_equal_a_plain_product_of_transforms(name, tool):
    robot = load_robot(name) if tool is None else load_robot(name).with_tool(tool)
    q = random_q(robot, 40, 1)
    for kind, world in worlds(robot).items():
        frames = world.frames(q)
        assert frames.shape == (40, 7, 4, 4)
        for k, q_row in enumerate(q):
            want = reference_frames(robot, world.dh_errors, world.base, world.placements, q_row)
            np.testing.assert_allclose(frames[k], np.array(want), atol=1e-9, err_msg=kind)
        want_targets = np.array([reference_target(world, q_row) for q_row in q])
        np.testing.assert_allclose(world.target_positions(q), want_targets, atol=1e-9, err_msg=kind)


@pytest.mark.parametrize("name", PRESETS)
def test_dh_errors_moved_into_placements_give_the_same_arm(name):
    robot = load_robot(name).with_tool(OFF_AXIS_TOOL)
    q = random_q(robot, 100, 8)
    for kind, world in worlds(robot).items():
        moved = world.placements_only()
        assert not moved.dh_errors.any()
        np.testing.assert_allclose(moved.target_positions(q), world.target_positions(q), atol=1e-9, err_msg=kind)
        a, b = world.frames(q), moved.frames(q)
        np.testing.assert_allclose(b[:, :-1, :3, 2], a[:, :-1, :3, 2], atol=1e-12, err_msg=kind)  # the same joint axes
        shift = b[:, :-1, :3, 3] - a[:, :-1, :3, 3]  # origins move only along those axes
        along = np.sum(shift * a[:, :-1, :3, 2], axis=-1, keepdims=True) * a[:, :-1, :3, 2]
        np.testing.assert_allclose(shift, along, atol=1e-9, err_msg=kind)


def test_a_frame_placement_tilts_the_next_joint_axis():
    """p_2 = 1 mrad about y_2 tilts axis 3 of kr10-paper (nominally parallel to axis 2) by 1 mrad."""
    robot = load_robot("kr10-paper")
    placements = np.zeros((6, 6))
    placements[1, 4] = 1e-3
    tilted = World(robot, np.zeros((6, 4)), np.zeros(6), placements)
    q = random_q(robot, 5, 2)
    z2_nominal = World.from_error_table(robot).frames(q)[:, 2, :3, 2]
    z2 = tilted.frames(q)[:, 2, :3, 2]
    np.testing.assert_allclose(np.arccos(np.clip(np.sum(z2 * z2_nominal, axis=1), -1, 1)), 1e-3, rtol=1e-6)
    assert not tilted.is_dh_only and es.make_world("table2", robot).is_dh_only


def mujoco_frames_and_target(model, q):
    data = mujoco.MjData(model)
    bodies = [model.body(BASE_BODY).id] + [model.body(link_name(i + 1)).id for i in range(q.shape[1])]
    site = model.site(TARGET_SITE).id
    frames, targets = [], []
    for q_row in q:
        data.qpos[:] = q_row
        mujoco.mj_kinematics(model, data)
        f = np.tile(np.eye(4), (len(bodies), 1, 1))
        f[:, :3, :3] = data.xmat[bodies].reshape(-1, 3, 3)
        f[:, :3, 3] = data.xpos[bodies] * 1e3
        frames.append(f)
        targets.append(data.site_xpos[site] * 1e3)
    return np.array(frames), np.array(targets)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("tool", [None, OFF_AXIS_TOOL])
def test_mujoco_world_equals_the_world_kinematics(name, tool):
    robot = load_robot(name) if tool is None else load_robot(name).with_tool(tool)
    q = random_q(robot, 300, 4)
    for kind, world in worlds(robot).items():
        frames, targets = mujoco_frames_and_target(build_model(world), q)
        want = world.frames(q)
        np.testing.assert_allclose(frames[..., :3, :3], want[..., :3, :3], atol=1e-12, err_msg=kind)
        np.testing.assert_allclose(frames[..., :3, 3], want[..., :3, 3], atol=1e-9, err_msg=kind)
        np.testing.assert_allclose(targets, world.target_positions(q), atol=1e-9, err_msg=kind)


def test_mujoco_hinges_turn_about_the_tilted_axes_with_the_joint_signs():
    robot = load_robot("kr10r1420")  # joints 1, 4 and 6 have sign -1
    world = worlds(robot)["large"]
    model = build_model(world)
    data = mujoco.MjData(model)
    q = random_q(robot, 1, 9)
    data.qpos[:] = q[0]
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    frames = world.frames(q)[0]
    for i in range(6):
        np.testing.assert_allclose(data.xaxis[i], robot.signs[i] * frames[i, :3, 2], atol=1e-12)
        np.testing.assert_allclose(data.xanchor[i] * 1e3, frames[i, :3, 3], atol=1e-9)


def test_dh_only_worlds_are_the_old_robot_plus_table_models():
    robot = load_robot("kr10-paper")
    table = es.make_error_table("table2", 6)
    q = random_q(robot, 50, 6)
    old = VirtualTracker(robot, table).true_positions(q)
    new = VirtualTracker(World.from_error_table(robot, table)).true_positions(q)
    assert np.array_equal(old, new)
    with pytest.raises(ValueError):
        as_world(World.from_error_table(robot, table), table)


def test_table2_zero_and_random_sets_keep_their_numbers():
    robot = load_robot("kr10-paper")
    assert np.array_equal(es.make_world("table2", robot).dh_errors, es.TABLE2)
    assert not es.make_world("zero", robot).dh_errors.any()
    for seed in (0, 7):
        # the random set's stream and draws: U[-1, 1] (6, 4) from SeedSequence([seed, "ERRS"]), scaled
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x45525253]))
        want = rng.uniform(-1.0, 1.0, size=(6, 4)) * np.array([0.25, 0.05, 0.05, 0.25])
        world = es.make_world("random", robot, seed=seed)
        assert np.array_equal(world.dh_errors, want) and world.is_dh_only
        assert np.array_equal(es.make_error_table("random", 6, rng=es.error_set_rng(seed)), want)


def test_realistic_world_is_reproducible_bit_for_bit_from_its_seed():
    robot = load_robot("kr10r1420")
    a, b, c = (es.make_world("realistic", robot, seed=s) for s in (11, 11, 12))
    for field in ("dh_errors", "base", "placements"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes()
        assert not np.array_equal(getattr(a, field), getattr(c, field))
    # its own stream: not the random set's, not default_rng(seed)'s
    assert not np.array_equal(a.dh_errors, es.make_world("random", robot, seed=11).dh_errors)
    assert not a.is_dh_only


def test_realistic_magnitudes_are_the_documented_tolerances():
    """docs/world.md: zero offsets 0.03 deg, lengths 0.1 mm, twists 0.1 mrad, frames 0.05 mm / 0.1 mrad,
    base 0.1 mm / 0.1 mrad tilt / 0.2 mrad yaw, flange 0.1 mm / 0.1 mrad; uniform within +-bound."""
    robot = load_robot("kr10-paper")
    dh_bound = np.array([0.1, 1e-4, math.radians(0.03), 0.1])
    frame_bound = np.array([0.05] * 3 + [1e-4] * 3)
    flange_bound = np.array([0.1] * 3 + [1e-4] * 3)
    base_bound = np.array([0.1] * 3 + [1e-4, 1e-4, 2e-4])
    draws = [es.make_world("realistic", robot, seed=s) for s in range(200)]
    dh = np.array([w.dh_errors for w in draws])
    frames = np.array([w.placements[:-1] for w in draws])
    flange = np.array([w.placements[-1] for w in draws])
    base = np.array([w.base for w in draws])
    for values, bound in ((dh, dh_bound), (frames, frame_bound), (flange, flange_bound), (base, base_bound)):
        ratio = np.abs(values) / bound
        assert ratio.max() <= 1.0
        assert np.all(ratio.reshape(-1, bound.size).max(axis=0) > 0.95)  # uniform: the bound is reached
        assert np.all(np.abs(ratio.reshape(-1, bound.size).mean(axis=0) - 0.5) < 0.05)  # E|U[-1, 1]| = 1/2


def test_make_error_table_refuses_a_world_with_placement_errors():
    with pytest.raises(InputError, match="realistic"):
        es.make_error_table("realistic", 6, rng=np.random.default_rng(0))
    with pytest.raises(InputError, match="unknown error set"):
        es.make_world("bogus", load_robot("kr10-paper"))


def test_sidecar_round_trip_of_a_realistic_world_is_exact(tmp_path):
    robot = load_robot("kr10r1420")
    world = es.make_world("realistic", robot, seed=5)
    dataset = simulate(world, n_poses=12, noise=IsotropicNoise(0.0), seed=2)
    assert "true_error_table" not in dataset.meta
    write_dataset(tmp_path / "m.csv", dataset)
    back = read_dataset(tmp_path / "m.csv", n_joints=6)
    again = World.from_description(robot, back.meta["true_world"])
    for field in ("dh_errors", "base", "placements"):
        assert getattr(again, field).tobytes() == getattr(world, field).tobytes()
    assert back.true_error_table is None
    # the measured points are the world's own kinematics at the recorded angles
    np.testing.assert_allclose(back.points_mm, world.target_positions(back.q), atol=1e-9)
    # and held-out "truth" errors use the world: zero for the world's own kinematics
    stats = truth_errors(robot, np.zeros(24), back)
    np.testing.assert_allclose(stats, np.linalg.norm(robot_nominal_points(robot, back.q) - world.target_positions(back.q), axis=1), atol=1e-9)


def robot_nominal_points(robot, q):
    return World.from_error_table(robot).target_positions(q)


def test_dh_only_sidecar_keeps_true_error_table_and_adds_the_world():
    robot = load_robot("kr10-paper")
    dataset = simulate(robot, es.make_error_table("table2", 6), 5, noise=IsotropicNoise(0.0), seed=0)
    assert dataset.meta["true_error_table"] == es.TABLE2.tolist()
    world = World.from_description(robot, json.loads(json.dumps(dataset.meta["true_world"])))
    assert world.is_dh_only and np.array_equal(world.dh_errors, es.TABLE2)


@pytest.mark.parametrize(
    "doc",
    [None, {"dh_errors": [[0.0] * 4] * 6, "base": [0.0] * 6}, {"dh_errors": [[0.0] * 4] * 5, "base": [0.0] * 6, "placements": [[0.0] * 6] * 6}],
)
def test_bad_world_description_is_an_input_error(doc):
    with pytest.raises(InputError):
        World.from_description(load_robot("kr10-paper"), doc)


def holding_torque_from_world(world, compliance, q):
    """(N, J) N m against gravity from the world's own frames (independent of MuJoCo): link i's mass at
    the middle of o_{i-1} -> o_i, the payload at its centre of mass in the flange frame."""
    gravity = np.array([0.0, 0.0, -9.81])
    f = world.frames(q)
    origins = f[:, :, :3, 3]
    points = [0.5 * (origins[:, i] + origins[:, i + 1]) for i in range(world.n_joints)]
    points.append(f[:, -1, :3, :3] @ np.array(compliance.payload_com_mm) + origins[:, -1])
    masses = list(compliance.link_mass_kg) + [compliance.payload_kg]
    torque = np.zeros((len(q), world.n_joints))
    for j in range(world.n_joints):
        axis = world.robot.signs[j] * f[:, j, :3, 2]
        for body in range(j, len(points)):
            torque[:, j] -= np.sum(np.cross(points[body] - origins[:, j], masses[body] * gravity) * 1e-3 * axis, axis=1)
    return torque


@pytest.mark.parametrize("name", PRESETS)
def test_gravity_sag_works_on_a_realistic_world(name):
    robot = load_robot(name)
    world = es.make_world("realistic", robot, seed=1)
    solver = SagSolver(world, compliance=KR10)
    q_cmd = random_q(robot, 10, 3) * 0.8
    want = holding_torque_from_world(world, KR10, q_cmd)
    np.testing.assert_allclose(solver.gravity_torque(q_cmd), want, atol=1e-6 * np.abs(want).max())
    q = solver.equilibrium(q_cmd)
    balance = np.array(KR10.stiffness_nm_per_rad) * (q - q_cmd) + holding_torque_from_world(world, KR10, q)
    assert np.abs(balance).max() < 1e-6
    assert 1e-5 < np.abs(q - q_cmd).max() < 5e-3
    # composed with backlash and encoders in one campaign; measured where the sagged arm really is
    effects = JointEffects(encoder_step_deg=0.001, backlash_deg=0.01, compliance=KR10)
    rigid = simulate(world, n_poses=8, noise=IsotropicNoise(0.0), seed=4)
    sagged = simulate(world, n_poses=8, noise=IsotropicNoise(0.0), seed=4, effects=effects)
    _, link = effects.realise(world, None, rigid.q_deg)
    np.testing.assert_allclose(sagged.points_mm, world.target_positions(link), atol=1e-9)
    assert np.linalg.norm(sagged.points_mm - rigid.points_mm, axis=1).max() > 0.05


def test_simulate_and_run_take_the_realistic_errors(cli, tmp_path):
    out = tmp_path / "m.csv"
    res = cli("simulate", "--robot", "kr10r1420", "--errors", "realistic", "--error-seed", 4, "--poses", 10, "--out", out)
    assert res.code == 0, res.err
    meta = json.loads(out.with_suffix(".json").read_text())
    assert "true_error_table" not in meta and meta["error_set"] == "realistic"
    world = World.from_description(load_robot("kr10r1420"), meta["true_world"])
    want = es.make_world("realistic", load_robot("kr10r1420"), seed=4)
    assert world.placements.tobytes() == want.placements.tobytes() and world.base.tobytes() == want.base.tobytes()
    run = tmp_path / "run"
    res = cli("run", "--robot", "kr10r1420", "--errors", "realistic", "--method", "lm", "--noise-mm", 0.01, "--poses", 30, "--validation-poses", 50, "--no-record", "--quiet", "--out", run)
    assert res.code == 0, res.err
    assert "true_world" in json.loads((run / "validation.json").read_text())
    doc = json.loads((run / "result.json").read_text())
    truth = by_hand_truth_errors(es.make_world("realistic", load_robot("kr10r1420"), seed=0), doc["error_table"], run / "validation.csv")
    # judged against the realistic world's true positions, not the noisy measured ones
    assert doc["validation"]["truth"]["mean_mm"] == pytest.approx(truth.mean(), rel=1e-9)
    assert doc["validation"]["truth"]["max_mm"] == pytest.approx(truth.max(), rel=1e-9)
    assert doc["validation"]["truth"]["mean_mm"] != pytest.approx(doc["validation"]["mean_mm"], rel=1e-6)


def by_hand_truth_errors(world, error_table, validation_csv):
    """(N,) |DH model with the identified error table - true world target| at the file's poses, mm."""
    data = read_dataset(validation_csv)
    model = World.from_error_table(world.robot, np.array(error_table))
    return np.array([np.linalg.norm(reference_target(model, q) - reference_target(world, q)) for q in data.q])


def test_calibrate_judges_a_realistic_dataset_against_its_true_world(cli, tmp_path):
    robot, seed = load_robot("kr10-paper"), 6
    ident, held_out = tmp_path / "ident.csv", tmp_path / "held_out.csv"
    for path, poses, pose_seed in ((ident, 30, 1), (held_out, 40, 2)):
        res = cli("simulate", "--robot", "kr10-paper", "--errors", "realistic", "--error-seed", seed, "--seed", pose_seed, "--poses", poses, "--noise-mm", 0.01, "--out", path)
        assert res.code == 0, res.err
    out = tmp_path / "result.json"
    res = cli("calibrate", ident, "--validate", held_out, "--method", "lm", "--quiet", "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    truth = by_hand_truth_errors(es.make_world("realistic", robot, seed=seed), doc["error_table"], held_out)
    assert doc["validation"]["truth"]["mean_mm"] == pytest.approx(truth.mean(), rel=1e-9)
    assert doc["validation"]["truth"]["rms_mm"] == pytest.approx(np.sqrt(np.mean(truth**2)), rel=1e-9)
    # the DH model cannot express the placement errors: well above the 0.01 mm noise's floor
    assert truth.mean() > 0.03


def test_the_error_seed_not_the_seed_chooses_the_arm(cli, tmp_path):
    """Issue 17: a second campaign with another --seed measured another realistic arm."""
    worlds = {}
    for name, extra in (("a", ["--seed", 0]), ("b", ["--seed", 1]), ("c", ["--seed", 1, "--error-seed", 2])):
        res = cli("simulate", "--errors", "realistic", "--poses", 10, "--noise-mm", 0.01, *extra, "--out", tmp_path / f"{name}.csv")
        assert res.code == 0, res.err
        worlds[name] = json.loads((tmp_path / f"{name}.json").read_text())["true_world"]
    assert worlds["a"] == worlds["b"]  # another --seed: other poses, the same arm
    assert worlds["c"] != worlds["a"]  # another --error-seed: another arm
    assert read_dataset(tmp_path / "a.csv").q_deg.tolist() != read_dataset(tmp_path / "b.csv").q_deg.tolist()
    ok = cli("calibrate", tmp_path / "a.csv", "--validate", tmp_path / "b.csv", "--method", "lm", "--quiet", "--out", tmp_path / "r.json")
    assert ok.code == 0, ok.err
    refused = cli("calibrate", tmp_path / "a.csv", "--validate", tmp_path / "c.csv", "--method", "lm", "--quiet", "--out", tmp_path / "r2.json")
    assert refused.code == 2 and "was simulated on another arm" in refused.err and not (tmp_path / "r2.json").exists()


def test_run_measures_the_default_arm_whatever_its_seed(tmp_path):
    from calsim.cli.calibrate_cmd import execute_run
    from calsim.models.error_sets import DEFAULT_ERROR_SEED

    doc = execute_run(tmp_path / "r", errors="realistic", seed=5, method="lm", poses=20, validation_poses=20, noise_mm=0.01, record=False, quiet=True, echo=False)
    assert doc["status"]
    sidecar = json.loads((tmp_path / "r" / "measurements.json").read_text())
    want = es.make_world("realistic", load_robot("kr10-paper"), seed=DEFAULT_ERROR_SEED)
    assert np.array_equal(np.array(sidecar["true_world"]["base"]), want.base)
