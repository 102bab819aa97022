"""Every model's export equals the calibration: URDF read by yourdfpy, MJCF by MuJoCo, TOML by calsim's loader."""

import io
from dataclasses import replace

import mujoco
import numpy as np
import pytest
import yourdfpy

from calsim.models.calibrated import arm_of_robot, arm_toml
from calsim.models.error_sets import make_world
from calsim.files.exceptions import InputError
from calsim.models.mjcf import qpos
from calsim.models.mjcf_export import arm_xml
from calsim.models.robot import load_robot, parse_robot
from calsim.models.urdf import arm_urdf, urdf_text
from calsim.optim.calibration import calibrate
from calsim.optim.exported import exported_arm, minimum_norm
from calsim.optim.idmodels import MODELS
from calsim.sim.campaign import simulate
from calsim.sim.compliance import KR10
from calsim.sim.joint_effects import JointEffects
from calsim.sim.noise import IsotropicNoise

OFF_AXIS = (30.0, 20.0, 100.0)
ESTIMATES = [(), ("base", "tool")]
TIAGO = "data/real/tiago-mocap/tiago_48_schunk.urdf"
# A small DH robot with a slide, a nominal base and a flange placement (models/robot.py schema).
SLIDER_TOML = """
name = "slider-arm"

[base]
placement = [120.0, -40.0, 300.0, 3.0, -5.0, 60.0]

[[joint]]
name = "lift"
type = "prismatic"
a_mm = 150.0
alpha_deg = 0.0
d_mm = 200.0
theta_offset_deg = 20.0
sign = -1
min_mm = 0.0
max_mm = 400.0

[[joint]]
a_mm = 350.0
alpha_deg = 0.0
d_mm = 0.0
theta_offset_deg = 0.0
min_deg = -150.0
max_deg = 150.0

[[joint]]
a_mm = 250.0
alpha_deg = 90.0
d_mm = 30.0
theta_offset_deg = 10.0
min_deg = -150.0
max_deg = 150.0

[[joint]]
a_mm = 0.0
alpha_deg = -90.0
d_mm = 180.0
theta_offset_deg = 0.0
min_deg = -170.0
max_deg = 170.0

[tool]
frame = "flange"
offset_mm = [15.0, -25.0, 60.0]
flange_rotation = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
flange_translation_mm = [5.0, 0.0, 12.0]
"""


def _robot(name):
    """KR10 (the paper's arm), the TIAGo chain (torso slide, URDF base and tip link) or the slider (DH, [base], flange)."""
    if name == "kr10":
        return load_robot("kr10-paper").with_tool(OFF_AXIS)
    if name == "tiago":
        return load_robot(TIAGO, tip_link="wrist_ft_tool_link").with_tool((20.0, -10.0, 80.0))
    return parse_robot(SLIDER_TOML, source="slider.toml")


def _data(compliance=False, tool=OFF_AXIS, robot="kr10"):
    arm = load_robot("kr10-paper").with_tool(tool) if robot == "kr10" else _robot(robot)
    world = make_world("realistic", arm, seed=0)
    effects = JointEffects(compliance=replace(KR10, payload_kg=10.0)) if compliance else None
    return arm, simulate(world, n_poses=25 if robot == "kr10" else 40, noise=IsotropicNoise(0.01), seed=1, effects=effects)


def _held_out(arm, n=15):
    return np.random.default_rng(5).uniform(arm.limits[:, 0], arm.limits[:, 1], (n, arm.n_joints))


def _urdf_points(text, q, robot):
    """yourdfpy's calsim_tcp (the measured point) in the world link, mm; a prismatic joint's URDF variable is metres."""
    urdf = yourdfpy.URDF.load(io.StringIO(text), build_scene_graph=True, load_meshes=False)
    out = []
    for row in qpos(robot, q):
        urdf.update_cfg(row)
        out.append(urdf.get_transform("calsim_tcp", "world")[:3, 3] * 1000.0)
    return np.array(out)


def _mjcf_points(text, q, robot):
    model = mujoco.MjModel.from_xml_string(text)
    data = mujoco.MjData(model)
    out = []
    for row in qpos(robot, q):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        out.append(data.site("target").xpos * 1000.0)
    return np.array(out)


@pytest.mark.parametrize("robot", ["kr10", "tiago", "slider"])
@pytest.mark.parametrize("estimate", ESTIMATES, ids=["frames-known", "base-tool-estimated"])
@pytest.mark.parametrize("model", list(MODELS))
def test_every_geometric_models_export_equals_the_calibration(model, estimate, robot):
    arm, data = _data(robot=robot)
    cal = calibrate(arm, data, method="lm", model=model, estimate=estimate)
    exported, kept = exported_arm(cal)
    q = _held_out(arm)
    raw, _ = exported_arm(cal, minimum=False)
    expected = cal.predict(arm.q_to_file(q))
    np.testing.assert_allclose(raw.positions(q), expected, rtol=0, atol=1e-9)  # the arm as identified is the calibration
    assert kept.kept_mm < 1e-9  # the minimum-norm solution keeps the identification poses' predictions
    target = exported.positions(q)
    np.testing.assert_allclose(_urdf_points(arm_urdf(exported), q, arm), target, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_mjcf_points(arm_xml(exported), q, arm), target, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arm_of_robot(parse_robot(arm_toml(exported))).positions(q), target, rtol=0, atol=1e-9)
    assert np.abs(target - expected).max() < 1e-6  # held out: only second-order effects of the removed directions


@pytest.mark.parametrize("estimate", ESTIMATES, ids=["frames-known", "base-tool-estimated"])
@pytest.mark.parametrize("model", [f"{m}+compliance" for m in MODELS])
def test_compliance_models_export_to_toml_exactly_and_to_mjcf_as_joint_stiffness(model, estimate):
    arm, data = _data(compliance=True)
    cal = calibrate(arm, data, method="lm", model=model, estimate=estimate)
    exported, kept = exported_arm(cal)
    q = _held_out(arm, 6)
    expected = cal.predict(np.degrees(q))
    assert kept.kept_mm < 1e-9
    np.testing.assert_allclose(exported.positions(q), expected, rtol=0, atol=1e-6)
    np.testing.assert_allclose(arm_of_robot(parse_robot(arm_toml(exported))).positions(q), exported.positions(q), rtol=0, atol=1e-9)
    with pytest.raises(InputError, match="URDF cannot express the joint compliance"):
        arm_urdf(exported)
    # MuJoCo's own static equilibrium with the exported stiffness, masses and gravity
    model_ = mujoco.MjModel.from_xml_string(arm_xml(exported))
    model_.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(model_)
    soft = np.flatnonzero(model_.jnt_stiffness > 0)
    assert soft.size >= 3

    def residual(v):
        d.qpos[:], d.qvel[:], d.qacc[:] = v, 0.0, 0.0
        mujoco.mj_inverse(model_, d)
        return d.qfrc_inverse[soft].copy()

    got = []
    for row in q:
        model_.qpos_spring[:] = row
        x = row.copy()
        for _ in range(20):
            r = residual(x)
            jac = np.empty((soft.size, soft.size))
            for k, j in enumerate(soft):
                step = x.copy()
                step[j] += 1e-6
                jac[:, k] = (residual(step) - r) / 1e-6
            dx = np.linalg.solve(jac, r)
            x[soft] -= dx
            if np.abs(dx).max() < 1e-13:
                break
        d.qpos[:] = x
        mujoco.mj_kinematics(model_, d)
        got.append(d.site("target").xpos * 1000.0)
    sag = np.abs(exported.rigid().positions(q) - expected).max()
    assert sag > 0.3  # the compliance matters here
    # exact equilibrium on the calibrated geometry vs the identified first-order model: second order in the sag
    np.testing.assert_allclose(np.array(got), expected, rtol=0, atol=2e-3)


def test_minimum_norm_puts_undetermined_directions_at_nominal():
    arm, data = _data(tool=(0.0, 0.0, 0.0))  # target on the J6 axis: dalpha6, dtheta6 undetermined
    cal = calibrate(arm, data, method="lm")
    x = cal.x.copy()
    names = cal.problem.names
    x[names.index("dalpha6")], x[names.index("dtheta6")] = 0.05, -0.007  # where a swarm may end (the box's edge)
    best = minimum_norm(cal.problem, x)
    assert best.kept_mm < 1e-9
    assert best.x[names.index("dalpha6")] == 0.0  # no effect on the point at any x: nominal
    # (dtheta6 stays: at the identified x, da6 != 0 puts the point off the J6 axis, so the data see it, weakly)
    # dd2 / dd3 (parallel axes): the identified sum is kept, split evenly in the scaled metric
    i2, i3 = names.index("dd2"), names.index("dd3")
    assert best.x[i2] + best.x[i3] == pytest.approx(x[i2] + x[i3], abs=2e-3)
    assert abs(best.x[i2] - best.x[i3]) < 0.5 * abs(x[i2] - x[i3])


def test_calibrated_toml_names_the_undetermined_directions_and_loads():
    arm, data = _data()
    cal = calibrate(arm, data, method="lm", model="dh-hayati", estimate=("base",))
    exported, _ = exported_arm(cal)
    text = arm_toml(exported)
    assert "[calibration]" in text and "base_placement" in text
    assert all(name in text for name in cal.identifiability.dependent)
    robot = parse_robot(text)
    assert robot.calibration is not None and robot.name == "kr10-paper-calibrated"


def test_a_calibrated_file_with_a_calibration_table_is_refused_as_a_nominal_robot(cli, tmp_path):
    arm, data = _data()
    cal = calibrate(arm, data, method="lm", model="joint-frames")
    path = tmp_path / "cal.toml"
    path.write_text(arm_toml(exported_arm(cal)[0]))
    from calsim.models.dataset import write_dataset

    write_dataset(tmp_path / "m.csv", data)
    res = cli("calibrate", tmp_path / "m.csv", "--robot", path, "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 2 and "[calibration] table" in res.err and len(res.err.strip().splitlines()) == 1
    assert not (tmp_path / "r.json").exists()


def test_urdf_has_world_tool0_nominal_limits_and_nonzero_drive_limits():
    arm, data = _data()
    cal = calibrate(arm, data, method="lm", estimate=("base", "tool"))
    urdf = yourdfpy.URDF.load(io.StringIO(arm_urdf(exported_arm(cal)[0])), build_scene_graph=True, load_meshes=False)
    assert urdf.base_link == "world" and {"tool0", "calsim_tcp"} <= set(urdf.link_map) and "flange" not in urdf.link_map and urdf.robot.name == "kr10-paper-calibrated"
    joints = [urdf.joint_map[name] for name in urdf.actuated_joint_names]
    np.testing.assert_array_equal([[j.limit.lower, j.limit.upper] for j in joints], arm.limits)
    assert all(j.limit.velocity > 0 and j.limit.effort > 0 for j in joints)
    assert all(urdf.link_map[f"link_{i}"].visuals for i in range(1, 7))
    base = urdf.get_transform("base_link", "world")
    assert np.abs(base[:3, 3]).max() > 0 or not np.allclose(base[:3, :3], np.eye(3))  # the estimated base is in the file


def test_urdf_of_a_urdf_robot_keeps_its_base_link_tip_link_and_slide():
    """The nominal TIAGo exported: tool0 (the flange) in base_link is the original file's tip link (yourdfpy on both files)."""
    robot = load_robot(TIAGO, tip_link="wrist_ft_tool_link")
    exported = yourdfpy.URDF.load(io.StringIO(urdf_text(robot)), build_scene_graph=True, load_meshes=False)
    original = yourdfpy.URDF.load(TIAGO, load_meshes=False, load_collision_meshes=False, build_collision_scene_graph=False)
    torso = exported.joint_map["torso_lift_joint"]
    assert torso.type == "prismatic" and [torso.limit.lower, torso.limit.upper] == [0.0, 0.35]  # metres, the file's own
    assert exported.actuated_joint_names == list(robot.joint_names)
    np.testing.assert_array_equal(exported.get_transform("base_link", "world"), np.eye(4))  # nothing estimated
    for row in qpos(robot, _held_out(robot, 8)):
        cfg = dict(zip(robot.joint_names, row))
        exported.update_cfg(cfg)
        original.update_cfg(cfg)
        got, want = exported.get_transform("tool0", "base_link"), original.get_transform("wrist_ft_tool_link", original.base_link)
        assert np.abs(got[:3, 3] - want[:3, 3]).max() * 1000.0 < 1e-9
        assert np.abs(got[:3, :3] - want[:3, :3]).max() < 1e-10  # rpy of nine origins in text: measured 5e-12


@pytest.mark.parametrize("robot", ["tiago", "slider"])
def test_calibrated_flange_and_slide_of_a_robot_with_a_base(robot):
    """Base and tool estimated: URDF tool0 = the arm's flange frame (DH frame J · E(p_J) · F); MJCF slides in metres."""
    arm, data = _data(robot=robot)
    exported, _ = exported_arm(calibrate(arm, data, method="lm", model="dh-hayati", estimate=("base", "tool")))
    q = _held_out(arm, 6)
    flange = exported.frames(q)[:, -1] @ arm.flange
    urdf = yourdfpy.URDF.load(io.StringIO(arm_urdf(exported)), build_scene_graph=True, load_meshes=False)
    for k, row in enumerate(qpos(arm, q)):
        urdf.update_cfg(row)
        got = urdf.get_transform("tool0", "world")
        assert np.abs(got[:3, 3] * 1000.0 - flange[k, :3, 3]).max() < 1e-9
        assert np.abs(got[:3, :3] - flange[k, :3, :3]).max() < 1e-10
    model = mujoco.MjModel.from_xml_string(arm_xml(exported))
    slide = int(np.flatnonzero(arm.prismatic)[0])
    assert model.jnt_type[slide] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_allclose(model.jnt_range[slide], arm.limits[slide] / 1000.0, rtol=0, atol=1e-12)


def test_fixed_parameters_export_at_nominal_and_only_free_ones_move():
    arm, data = _data()
    cal = calibrate(arm, data, method="lm", fix="dalpha*,dd2")
    names = cal.problem.names
    fixed = [names.index(n) for n in ("dalpha1", "dalpha2", "dalpha3", "dalpha4", "dalpha5", "dalpha6", "dd2")]
    best = minimum_norm(cal.problem, cal.x)
    assert best.kept_mm < 1e-9 and np.all(best.x[fixed] == 0.0)
    exported, _ = exported_arm(cal)
    assert np.all(exported.dh_errors[:, 1] == 0.0) and exported.dh_errors[1, 3] == 0.0
    # the same step over every column would move them: the restriction is what keeps them at nominal
    everything = minimum_norm(replace(cal.problem, free=np.ones(cal.problem.n_params, bool)), cal.x)
    assert np.abs(everything.x[fixed]).max() > 1e-6


def test_offsets_model_exports_only_zero_offsets_with_a_fixed_one_at_nominal():
    arm, data = _data(robot="tiago")
    cal = calibrate(arm, data, method="lm", model="offsets", fix="dtheta8", estimate=("base", "tool"))
    exported, kept = exported_arm(cal)
    assert kept.kept_mm < 1e-9
    slide = np.asarray(arm.prismatic)
    table = exported.dh_errors
    assert table[7, 2] == 0.0 and np.abs(table[~slide, 2]).max() > 0 and np.abs(table[slide, 3]).max() > 0
    assert np.all(table[:, :2] == 0.0) and np.all(table[~slide, 3] == 0.0) and np.all(table[slide, 2] == 0.0)
    q = _held_out(arm)
    np.testing.assert_allclose(_urdf_points(arm_urdf(exported), q, arm), cal.predict(arm.q_to_file(q)), rtol=0, atol=1e-9)


def test_a_compliant_prismatic_robot_exports_to_toml_exactly_and_keeps_its_slide_rigid():
    arm, data = _data(robot="tiago")
    cal = calibrate(arm, data, method="lm", model="dh+compliance", estimate=("base", "tool"))
    exported, kept = exported_arm(cal)
    q = _held_out(arm, 6)
    assert kept.kept_mm < 1e-9
    np.testing.assert_allclose(exported.positions(q), cal.predict(arm.q_to_file(q)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(arm_of_robot(parse_robot(arm_toml(exported))).positions(q), exported.positions(q), rtol=0, atol=1e-9)
    with pytest.raises(InputError, match="URDF cannot express the joint compliance"):
        arm_urdf(exported)
    c = exported.compliance_urad_per_nm
    assert c[0] == 0.0 and np.any(c > 0)  # the torso slide carries no compliance parameter
    model = mujoco.MjModel.from_xml_string(arm_xml(exported))
    np.testing.assert_allclose(model.jnt_stiffness, np.where(c > 0, 1e6 / np.where(c > 0, c, 1.0), 0.0), rtol=1e-12)
    np.testing.assert_allclose(_mjcf_points(arm_xml(exported.rigid()), q, arm), exported.rigid().positions(q), rtol=0, atol=1e-9)


@pytest.mark.parametrize("robot", ["kr10", "tiago"])
def test_lumped_gravity_models_export_to_toml_exactly_and_are_refused_by_urdf_and_mjcf(robot):
    arm, data = _data(compliance=robot == "kr10", robot=robot)
    cal = calibrate(arm, data, method="lm", model="dh+gravity", estimate=("base", "tool"))
    raw, _ = exported_arm(cal, minimum=False)
    exported, kept = exported_arm(cal)
    q = _held_out(arm, 6)
    expected = cal.predict(arm.q_to_file(q))
    np.testing.assert_allclose(raw.positions(q), expected, rtol=0, atol=1e-9)
    assert kept.kept_mm < 1e-9 and exported.has_lumped_gravity
    np.testing.assert_allclose(exported.positions(q), expected, rtol=0, atol=1e-6)
    text = arm_toml(exported)
    assert "gravity_terms_urad" in text
    np.testing.assert_allclose(arm_of_robot(parse_robot(text)).positions(q), exported.positions(q), rtol=0, atol=1e-9)
    if robot == "kr10":
        assert np.abs(exported.rigid().positions(q) - expected).max() > 0.3  # the sag matters here
    with pytest.raises(InputError, match="URDF cannot express the lumped gravity sag"):
        arm_urdf(exported)
    with pytest.raises(InputError, match="MJCF cannot express the lumped gravity sag"):
        arm_xml(exported)


def test_a_lumped_gravity_model_with_an_mjcf_export_is_refused_before_any_work(cli, tmp_path):
    from calsim.models.dataset import write_dataset

    arm, data = _data()
    write_dataset(tmp_path / "m.csv", data)
    res = cli("calibrate", tmp_path / "m.csv", "--model", "dh+gravity", "--method", "lm", "--out", tmp_path / "r.json", "--export-mjcf", tmp_path / "a.xml", "--quiet")
    assert res.code == 2 and "lumped gravity sag" in res.err and len(res.err.strip().splitlines()) == 1
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "a.xml").exists()
