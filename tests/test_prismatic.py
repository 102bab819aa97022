"""Prismatic joints and a robot base placement in every layer, against hand-built chains and finite differences."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.dataset import Dataset, read_dataset, write_dataset
from calsim.files.exceptions import InputError
from calsim.models.masses import gravity_torque, mass_model
from calsim.models.robot import load_robot, parse_robot
from calsim.models.world import World
from calsim.optim.idmodels import build_model

ROBOT_TOML = """
name = "slider"

[base]
placement = [10.0, -20.0, 30.0, 5.0, -10.0, 90.0]

[[joint]]
name = "lift"
type = "prismatic"
a_mm = 100.0
alpha_deg = 90.0
d_mm = 50.0
theta_offset_deg = 30.0
sign = -1
min_mm = 0.0
max_mm = 400.0
mass_kg = 10.0

[[joint]]
a_mm = 300.0
alpha_deg = 0.0
d_mm = 0.0
theta_offset_deg = 0.0
min_deg = -170.0
max_deg = 170.0
mass_kg = 5.0

[[joint]]
a_mm = 40.0
alpha_deg = -90.0
d_mm = 120.0
theta_offset_deg = 10.0
min_deg = -170.0
max_deg = 170.0
mass_kg = 2.0

[tool]
offset_mm = [10.0, 20.0, 30.0]
"""


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _tr(x, y, z):
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def _hand_target(q) -> np.ndarray:
    """The chain written out link by link: base Trans · Rz Ry Rx, then the three DH links."""
    d = np.radians
    base = _tr(10, -20, 30) @ _rz(d(90)) @ _ry(d(-10)) @ _rx(d(5))
    t = base @ _rz(d(30)) @ _tr(0, 0, 50 - q[0]) @ _tr(100, 0, 0) @ _rx(d(90))
    t = t @ _rz(q[1]) @ _tr(300, 0, 0)
    t = t @ _rz(d(10) + q[2]) @ _tr(0, 0, 120) @ _tr(40, 0, 0) @ _rx(d(-90))
    return (t @ np.array([10.0, 20.0, 30.0, 1.0]))[:3]


@pytest.fixture(scope="module")
def robot():
    return parse_robot(ROBOT_TOML, source="slider.toml")


def _q(robot, n=12, seed=0):
    return np.random.default_rng(seed).uniform(robot.limits[:, 0], robot.limits[:, 1], size=(n, robot.n_joints))


def test_prismatic_robot_file_reads_kind_range_and_names(robot):
    assert [j.kind for j in robot.joints] == ["prismatic", "revolute", "revolute"]
    assert robot.joint_names == ("lift", "q2", "q3")
    assert robot.limits[0].tolist() == [0.0, 400.0]
    assert robot.has_base and robot.joint_units == ("mm", "deg", "deg")


def test_positions_equal_the_hand_built_chain(robot):
    q = _q(robot)
    expected = np.array([_hand_target(row) for row in q])
    zero = np.zeros(robot.n_params)
    assert np.abs(kinematics.positions(robot, zero, q) - expected).max() < 1e-9
    assert np.abs(kinematics.walk_positions(robot, zero[None], q)[0] - expected).max() < 1e-9
    f = kinematics.frames(robot, zero, q)[:, -1]
    assert np.abs(f[:, :3, :3] @ robot.tool + f[:, :3, 3] - expected).max() < 1e-9
    for name in ("dh", "joint-frames", "dh-hayati"):  # x = 0 is the nominal robot in every model
        model = build_model(name, robot)
        assert np.abs(model.positions(np.zeros(model.n_params), q) - expected).max() < 1e-9, name


def test_a_prismatic_offset_error_is_a_length_along_the_joint_variable(robot):
    """dd of the sliding joint moves d exactly as the joint variable does (d = d0 + dd + s q, s = -1)."""
    q = _q(robot)
    errors = np.zeros(robot.n_params)
    errors[3] = 2.5  # dd1, mm
    shifted = q.copy()
    shifted[:, 0] -= 2.5
    assert np.abs(kinematics.positions(robot, errors, q) - kinematics.positions(robot, np.zeros(robot.n_params), shifted)).max() < 1e-9


def test_distance_objectives_map_measured_points_through_the_base(robot):
    q = _q(robot)
    rng = np.random.default_rng(1)
    errors = rng.normal(0, 0.01, (3, robot.n_params))
    measured = kinematics.positions(robot, np.zeros(robot.n_params), q) + rng.normal(0, 0.1, (len(q), 3))
    poses = kinematics.prepare_poses(robot, q)
    predicted = kinematics.positions(robot, errors, poses)
    assert np.allclose(kinematics.distance_sum(robot, errors, poses, measured), np.linalg.norm(predicted - measured, axis=-1).sum(axis=-1), rtol=1e-12)
    assert np.allclose(kinematics.squared_sum(robot, errors, poses, measured), ((predicted - measured) ** 2).sum(axis=(-1, -2)), rtol=1e-12)


@pytest.mark.parametrize("name", ["dh", "dh-hayati", "joint-frames", "dh+compliance", "joint-frames+compliance"])
def test_model_jacobians_equal_central_differences(robot, name):
    model = build_model(name, robot)
    rng = np.random.default_rng(2)
    x = rng.normal(0, 1e-3, model.n_params)
    q = _q(robot, 6, 3)
    jac = model.jacobian(x, q)
    step = 1e-6
    for k in range(model.n_params):
        e = np.zeros(model.n_params)
        e[k] = step
        numeric = (model.positions(x + e, q) - model.positions(x - e, q)) / (2 * step)
        assert np.abs(jac[:, :, k] - numeric).max() < 1e-5, model.names[k]


def test_joint_jacobian_of_a_slide_is_its_axis(robot):
    model = build_model("dh", robot)
    q = _q(robot, 5, 4)
    jac = model.joint_jacobian(np.zeros(model.n_params), q)
    step = 1e-6
    for i in range(robot.n_joints):
        e = np.zeros(robot.n_joints)
        e[i] = step
        numeric = (model.positions(np.zeros(model.n_params), q + e) - model.positions(np.zeros(model.n_params), q - e)) / (2 * step)
        assert np.abs(jac[:, :, i] - numeric).max() < 1e-5


def test_world_and_mujoco_model_agree_with_the_kinematics(robot):
    """A perturbed world: World frames (numpy) and MuJoCo (slide joint, base at B · E(b)) give the same targets."""
    from calsim.sim.tracker import VirtualTracker

    rng = np.random.default_rng(5)
    world = World(robot, rng.normal(0, 0.1, (3, 4)), rng.normal(0, 0.5, 6), rng.normal(0, 0.5, (3, 6)))
    q = _q(robot, 10, 6)
    mujoco_mm = VirtualTracker(world).true_positions(q)
    assert np.abs(mujoco_mm - world.target_positions(q)).max() < 1e-9
    nominal = World.from_error_table(robot, np.zeros((3, 4)))
    assert np.abs(VirtualTracker(nominal).true_positions(q) - kinematics.positions(robot, np.zeros(robot.n_params), q)).max() < 1e-9


def test_gravity_on_a_slide_is_the_weight_it_carries_along_its_axis(robot):
    masses = mass_model(robot)
    q = _q(robot, 4, 7)
    torque = gravity_torque(robot, masses, q)
    axis = kinematics.joint_axes(robot, kinematics.frames(robot, np.zeros(robot.n_params), q))[0][:, 0]  # (N, 3)
    assert np.allclose(torque[:, 0], -(axis @ np.array([0.0, 0.0, -9.81])) * 17.0, rtol=1e-12) or np.allclose(
        torque[:, 0], -(axis @ np.array([0.0, 0.0, -9.80665])) * 17.0, rtol=1e-12
    )


def test_compliance_leaves_prismatic_joints_rigid_and_refuses_naming_them(robot):
    model = build_model("dh+compliance", robot)
    assert model.names[-2:] == ("c2_urad_per_nm", "c3_urad_per_nm")
    with pytest.raises(InputError, match="prismatic"):
        build_model("dh+compliance", robot, compliance_joints=[1, 2])


def test_dataset_of_a_prismatic_robot_writes_mm_columns_and_reads_them_back(robot, tmp_path):
    q_file = robot.q_to_file(_q(robot, 3, 8))
    data = Dataset(q_file, np.zeros((3, 3)), {"joint_units": list(robot.joint_units)})
    write_dataset(tmp_path / "d.csv", data)
    assert (tmp_path / "d.csv").read_text().splitlines()[0] == "q1_mm,q2_deg,q3_deg,x_mm,y_mm,z_mm"
    back = read_dataset(tmp_path / "d.csv")
    assert np.array_equal(back.q, robot.q_from_file(q_file))
    assert np.array_equal(back.q[:, 0], q_file[:, 0])  # mm stay mm


def test_pose_sampling_stays_inside_the_travel_in_mm():
    """The TIAGo's torso (0..350 mm): samples cover its travel in mm, 5 mm (--margin-deg read as mm) inside."""
    from pathlib import Path

    from calsim.models.robot import load_robot
    from calsim.sim.poses import sample_poses
    from calsim.sim.tracker import VirtualTracker

    tiago = load_robot(Path(__file__).resolve().parents[1] / "data/real/tiago-mocap/tiago_48_schunk.urdf", tip_link="wrist_ft_tool_link")
    q = sample_poses(VirtualTracker(tiago, np.zeros((8, 4))), 40, np.random.default_rng(9), margin_deg=5.0)
    assert q[:, 0].min() >= 5.0 and q[:, 0].max() <= 345.0
    assert q[:, 0].max() - q[:, 0].min() > 150.0  # spread over the travel, not over a few "degrees"


@pytest.mark.parametrize(
    "edit,message",
    [
        (("min_mm = 0.0", "min_deg = 0.0"), "min_mm / max_mm"),
        (('type = "prismatic"', 'type = "helical"'), "'type' must be one of"),
        (("max_mm = 400.0", "max_mm = -1.0"), "not below max_mm"),
        (("placement = [10.0, -20.0, 30.0, 5.0, -10.0, 90.0]", "placement = [10.0, -20.0]"), "six numbers"),
        (("placement = [10.0, -20.0, 30.0, 5.0, -10.0, 90.0]", "rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]"), "rotation matrix"),
        (("[base]", "[bass]"), "unknown key"),
    ],
)
def test_bad_prismatic_or_base_entries_are_input_errors(edit, message):
    with pytest.raises(InputError, match=message):
        parse_robot(ROBOT_TOML.replace(*edit), source="bad.toml")


def test_modified_dh_prismatic_robot_equals_its_hand_built_chain():
    """convention = "modified": T_i = Rx(alpha) Tx(a) Rz(theta) Tz(d + s q) for the slide."""
    robot = parse_robot('convention = "modified"\n' + ROBOT_TOML, source="modified.toml")
    d = np.radians
    q = _q(robot, 8, 10)
    for row, got in zip(q, kinematics.positions(robot, np.zeros(robot.n_params), q)):
        t = _tr(10, -20, 30) @ _rz(d(90)) @ _ry(d(-10)) @ _rx(d(5))
        t = t @ _rx(d(90)) @ _tr(100, 0, 0) @ _rz(d(30)) @ _tr(0, 0, 50 - row[0])
        t = t @ _rx(0.0) @ _tr(300, 0, 0) @ _rz(row[1])
        t = t @ _rx(d(-90)) @ _tr(40, 0, 0) @ _rz(d(10) + row[2]) @ _tr(0, 0, 120)
        assert np.abs(got - (t @ np.array([10.0, 20.0, 30.0, 1.0]))[:3]).max() < 1e-9
    model = build_model("joint-frames", robot)
    assert np.abs(model.positions(np.zeros(model.n_params), q) - kinematics.positions(robot, np.zeros(robot.n_params), q)).max() < 1e-9


def test_the_lumped_gravity_terms_of_a_slide_are_zero():
    from calsim.models.lumped_gravity import gravity_regressor, parameter_layout

    robot = load_robot(Path(__file__).resolve().parent.parent / "data" / "real" / "tiago-mocap" / "tiago_48_schunk.urdf", tip_link="wrist_ft_tool_link")
    rng = np.random.default_rng(3)
    q = np.column_stack([rng.uniform(15.0, 350.0, 5), rng.uniform(-1.0, 1.0, (5, 7))])
    phi = gravity_regressor(robot, q)
    torso = [m for m, (i, _, _) in enumerate(parameter_layout(robot.n_joints)) if i == 0]
    assert np.all(phi[:, 0, :] == 0) and np.all(phi[:, :, torso] == 0)
    assert np.abs(phi[:, 2, :]).max() > 0.1  # the shoulder's terms are there
