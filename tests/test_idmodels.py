"""The identification-model registry: every model's Jacobian, nesting, objectives, frame blocks, counts."""

import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.models.error_sets import param_names
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.optim.identifiability import analyse_model, analyse_robot
from calsim.optim.idmodels import MODELS, build_model, get_model
from calsim.optim.problem import Problem, default_bounds
from calsim.optim.registry import METHODS as METHODS_REGISTRY

ALL = [name + suffix for name in MODELS for suffix in ("", "+compliance", "+gravity")]
PRESETS = ("kr10-paper", "kr10r1420")


def _random_q(robot, n, rng):
    return rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (n, robot.n_joints))


# Central differences with h = 1e-6 on target positions of ~1000 mm resolve a derivative to about
# eps * 1000 mm / h ~ 2e-7 mm per unit (rounding) plus h^2-order truncation: the tolerance below.
FD_ATOL, FD_RTOL = 2e-6, 1e-7


def _close_to_differences(analytic, numeric) -> bool:
    return bool(np.all(np.abs(analytic - numeric) <= FD_ATOL + FD_RTOL * np.abs(analytic)))


def _central_differences(fun, x, h):
    cols = []
    for k in range(x.size):
        step = np.zeros_like(x)
        step[k] = h
        cols.append((fun(x + step) - fun(x - step)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("name", ALL)
def test_jacobian_matches_central_differences(name, preset):
    robot = load_robot(preset).with_tool((30.0, 20.0, 100.0))  # off-axis: every column moves the target
    model = build_model(name, robot, payload_kg=10.0)
    rng = np.random.default_rng(hash((name, preset)) % 2**32)
    lower, upper = model.default_bounds()
    for _ in range(3):
        x = rng.uniform(lower, upper) * 0.7
        q = _random_q(robot, 6, rng)
        analytic = model.jacobian(x, q)
        numeric = _central_differences(lambda v: model.positions(v, q), x, 1e-6)
        assert analytic.shape == (6, 3, model.n_params)
        assert _close_to_differences(analytic, numeric)


@pytest.mark.parametrize("name", ALL)
def test_every_model_is_the_nominal_arm_at_zero(name):
    robot = load_robot("kr10r1420").with_tool((5.0, -3.0, 40.0))
    model = build_model(name, robot, payload_kg=0.0, mass_scale=0.0)  # no gravity: no sag at x = 0 either way
    q = _random_q(robot, 7, np.random.default_rng(1))
    nominal = kinematics.positions(robot, np.zeros(robot.n_params), q)
    np.testing.assert_allclose(model.positions(np.zeros(model.n_params), q), nominal, atol=1e-9)


@pytest.mark.parametrize("name", ALL)
def test_positions_batch_frames_and_objectives_agree(name):
    robot = load_robot("kr10-paper").with_tool((10.0, 0.0, 50.0))
    model = build_model(name, robot, payload_kg=5.0)
    rng = np.random.default_rng(2)
    lower, upper = model.default_bounds()
    x = rng.uniform(lower, upper, (4, model.n_params))
    poses = kinematics.prepare_poses(robot, _random_q(robot, 5, rng))
    batch = model.positions(x, poses)
    assert batch.shape == (4, 5, 3)
    for k in range(4):
        np.testing.assert_allclose(model.positions(x[k], poses.q), batch[k], atol=1e-9)
        np.testing.assert_allclose(model.target(x[k], poses.q), batch[k], atol=1e-9)  # 4x4 frames: another path
    measured = batch[0] + rng.normal(0, 0.1, batch[0].shape)
    err = np.linalg.norm(batch - measured, axis=-1)
    np.testing.assert_allclose(model.fitness(x, poses, measured), err.sum(axis=1), rtol=1e-12)


@pytest.mark.parametrize("name", ALL)
def test_names_units_and_bounds_are_consistent(name):
    model = build_model(name, load_robot("kr10-paper"))
    lower, upper = model.default_bounds()
    assert len(set(model.names)) == model.n_params == len(model.units) == model.length_mask.size == lower.size
    assert np.all(lower <= 0) and np.all(upper >= 0) and np.all(lower < upper)
    assert all(u == "mm" for u, m in zip(model.units, model.length_mask) if m)
    assert model.describe()["name"] == get_model(name).name


def test_dh_model_is_todays_24_vector_and_kernels():
    robot = load_robot("kr10-paper")
    model = build_model("dh", robot)
    assert list(model.names) == param_names(6)
    lower, upper = model.default_bounds()
    ref_lower, ref_upper = default_bounds(6)
    assert np.array_equal(lower, ref_lower) and np.array_equal(upper, ref_upper)
    rng = np.random.default_rng(3)
    x = rng.uniform(lower, upper, (50, 24))
    poses = kinematics.prepare_poses(robot, _random_q(robot, 20, rng))
    measured = kinematics.positions(robot, np.zeros(24), poses)
    # the compiled kernels, called exactly as before: equal bit for bit
    assert np.array_equal(model.fitness(x, poses, measured), kinematics.distance_sum(robot, x, poses, measured))
    assert np.array_equal(model.positions(x, poses), kinematics.positions(robot, x, poses))
    # the numpy walk (per-vector joint angles, used under +compliance) is the same kinematics
    np.testing.assert_allclose(kinematics.walk_positions(robot, x, np.broadcast_to(poses.q, (50, 20, 6))), model.positions(x, poses), atol=1e-9)
    data = Dataset(np.degrees(poses.q), measured)
    problem = Problem.from_dataset(robot, data)
    assert problem.model.name == "dh" and problem.names == param_names(6)
    assert np.array_equal(problem.fitness(x), kinematics.distance_sum(robot, x, problem.poses, problem.measured))
    assert np.array_equal(problem.jacobian(x[0]), kinematics.jacobian(robot, x[0], problem.poses.q).reshape(-1, 24))


@pytest.mark.parametrize("name", ALL)
def test_frame_blocks_compose_with_every_model(name):
    robot = load_robot("kr10-paper").with_tool((0.0, 0.0, 80.0))
    rng = np.random.default_rng(4)
    q = _random_q(robot, 8, rng)
    data = Dataset(np.degrees(q), kinematics.positions(robot, np.zeros(24), q) + 1.0, {"joint_effects": {"compliance": {"payload_kg": 7.0}}})
    problem = Problem.from_dataset(robot, data, model=name, estimate=("base", "tool"))
    n_model = problem.model.n_params
    assert problem.n_params == n_model + 9 and problem.names[n_model:n_model + 1] == ["base_x_mm"]
    if "compliance" in name:
        assert problem.model.masses.payload_kg == 7.0  # read from the sidecar
    x = rng.uniform(problem.lower, problem.upper) * 0.5
    numeric = _central_differences(lambda v: problem.predict(v).reshape(-1), x, 1e-6)
    analytic = problem.jacobian(x)
    assert _close_to_differences(analytic, numeric)


def _kr10_poses(preset, n=20, seed=0):
    from calsim.sim.poses import sample_poses
    from calsim.sim.campaign import campaign_rngs
    from calsim.sim.tracker import VirtualTracker

    arm = load_robot(preset)
    return arm, np.radians(sample_poses(VirtualTracker(arm, np.zeros((6, 4))), n, campaign_rngs(seed)[0]))


def test_identifiable_counts_per_model_at_20_random_poses():
    """dh 19 (docs/design.md); Hayati's beta2 replaces the dd2 = dd3 dependency by an identifiable
    tilt (20); joint-frames 25 as FIGAROH finds on this arm; compliance adds c2..c5 (A1 is vertical,
    A6 carries no torque with the masses on its axis)."""
    arm, q = _kr10_poses("kr10-paper")
    counts = {name: analyse_model(build_model(name, arm, payload_kg=10.0), q) for name in ALL}
    assert counts["dh"].rank == analyse_robot(arm, q).rank == 19
    assert counts["dh-hayati"].rank == 20 and "dbeta2" in counts["dh-hayati"].identifiable
    assert counts["joint-frames"].rank == 25
    for name in MODELS:
        report = counts[name + "+compliance"]
        assert report.rank == counts[name].rank + 4
        assert set(report.unobservable) >= {"c1_urad_per_nm", "c6_urad_per_nm"}


def test_unknown_model_names_are_input_errors():
    for bad in ("nope", "dh+stiffness", "joint-frames+compliance+compliance", ""):
        with pytest.raises(InputError, match="unknown model"):
            get_model(bad)
    assert get_model("DH-Hayati+Compliance").name == "dh-hayati+compliance"


def test_joint_frames_is_the_worlds_chain():
    """With no DH errors, a world of base and frame placements is exactly the joint-frames model at
    x = (b, p_1..p_J): the shared convention (models/world.py, optim/idmodels/joint_frames.py)."""
    from calsim.models.world import World

    robot = load_robot("kr10r1420").with_tool((20.0, -10.0, 90.0))
    rng = np.random.default_rng(6)
    base, places = rng.uniform(-0.5, 0.5, 6) * [1, 1, 1, 0.01, 0.01, 0.01], rng.uniform(-0.5, 0.5, (6, 6)) * [1, 1, 1, 0.01, 0.01, 0.01]
    world = World(robot, np.zeros((6, 4)), base, places)
    q = _random_q(robot, 10, rng)
    model = build_model("joint-frames", robot)
    np.testing.assert_allclose(model.positions(np.concatenate([base, places.reshape(-1)]), q), world.target_positions(q), atol=1e-9)


def test_pose_selection_runs_on_every_model():
    from calsim.optim.pose_selection import select_poses

    robot = load_robot("kr10-paper")
    q = _random_q(robot, 120, np.random.default_rng(7))
    for name in ALL:
        model = build_model(name, robot, payload_kg=10.0)
        rank = analyse_model(model, q).rank
        k = max(15, -(-rank // 3))  # +gravity identifies more than 15 poses' 45 equations can hold
        chosen = select_poses(model.jacobian(np.zeros(model.n_params), q), model.names, model.length_mask, k)
        assert chosen.rank == rank and chosen.set_rank == rank  # k chosen poses identify all the pool can


def _small(identifier):
    """The same identifier with a tiny budget: the point is that it runs on the model's vector."""
    from dataclasses import fields, replace

    budgets = {"particles": 12, "iterations": 3, "maxiter": 2, "popsize": 2, "maxfun": 150, "population": 12, "generations": 2, "wolves": 12}
    if hasattr(identifier, "config"):  # a swarm
        return replace(identifier, config=replace(identifier.config, particles=12, iterations=3))
    if hasattr(identifier, "first"):  # memetic
        return replace(identifier, first=_small(identifier.first), second=_small(identifier.second))
    names = {f.name for f in fields(identifier)}
    return replace(identifier, **{k: v for k, v in budgets.items() if k in names})


@pytest.mark.parametrize("method", list(METHODS_REGISTRY))
def test_every_identifier_runs_on_every_models_vector(method):
    robot = load_robot("kr10-paper")
    rng = np.random.default_rng(8)
    q = _random_q(robot, 12, rng)
    data = Dataset(np.degrees(q), kinematics.positions(robot, rng.uniform(-0.05, 0.05, 24) * np.tile([1, 0.01, 0.01, 1], 6), q))
    identifier = _small(METHODS_REGISTRY[method].identifier)
    for name in ("joint-frames+compliance", "dh-hayati"):
        problem = Problem.from_dataset(robot, data, model=name, estimate=("tool",), payload_kg=5.0)
        # budget=None: the small configured iterations above, not the default 40,000 evaluations
        result = identifier.solve(problem, rng=np.random.default_rng(0), method=method, budget=None)
        assert result.x.shape == (problem.n_params,) and np.isfinite(result.fun)
        np.testing.assert_allclose(result.fun, problem.position_errors(result.x).sum(), rtol=1e-9)
        if METHODS_REGISTRY[method].family in ("swarm", "global"):  # bounded searches stay in the model's box
            assert np.all((result.x >= problem.lower - 1e-12) & (result.x <= problem.upper + 1e-12))
