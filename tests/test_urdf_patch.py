"""--export-urdf on a URDF robot patches the user's file: names and the rest kept, FK = the calibration.

References: yourdfpy's and MuJoCo's own URDF readers (forward kinematics of the patched file),
ElementTree for "everything else unchanged", and ROS-Industrial's KR10 R1420 chain written out by
hand for the DH preset's ``tool0``.
"""

import csv
import io
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yourdfpy

from calsim.files.exceptions import InputError
from calsim.models.error_sets import make_world
from calsim.models.mjcf import qpos
from calsim.models.robot import load_robot
from calsim.models.urdf import arm_urdf, export_urdf, urdf_text
from calsim.models.urdf_patch import MEASUREMENT_LINK, TCP_LINK, rpy
from calsim.models.transforms import placement
from calsim.optim.calibration import calibrate
from calsim.optim.exported import exported_arm
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

TIAGO = "data/real/tiago-mocap/tiago_48_schunk.urdf"
KR10 = Path(__file__).parent / "data" / "kr10r1420.urdf"
UR10 = Path("/work/shared/data/ipa-ur10-lasertracker/nominal/ur10_robot.urdf")
MODELS = ["dh", "dh-hayati", "joint-frames", "offsets"]  # every URDF-expressible model
ESTIMATES = [(), ("base", "tool")]
# What a user's KR10 file holds besides the chain: a side link with mesh and inertial, a transmission, gazebo tags.
KR10_EXTRAS = """
  <link name="camera_link">
    <visual><geometry><mesh filename="package://cell/meshes/camera.stl" scale="0.001 0.001 0.001"/></geometry></visual>
    <inertial><origin xyz="0.01 0 0.02" rpy="0 0 0"/><mass value="0.4"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
  </link>
  <joint name="camera_mount" type="fixed">
    <parent link="link_3"/><child link="camera_link"/><origin xyz="0.1 0.05 0.2" rpy="0.1 0.2 0.3"/>
  </joint>
  <transmission name="a1_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_a1"><hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface></joint>
  </transmission>
  <gazebo reference="link_2"><material>Gazebo/Orange</material></gazebo>
"""


@pytest.fixture(scope="module")
def kr10_file(tmp_path_factory):
    """ROS-Industrial's KR10 R1420 URDF (tests/data) with a user's extras added; tip tool0."""
    text = KR10.read_text()
    path = tmp_path_factory.mktemp("kr10") / "kr10.urdf"
    path.write_text(text.replace("</robot>", KR10_EXTRAS + "</robot>"))
    return path


def _robot(name, kr10_file):
    if name == "tiago":
        return load_robot(TIAGO, tip_link="wrist_ft_tool_link").with_tool((20.0, -10.0, 80.0), frame="flange")
    if name == "ur10":
        if not UR10.is_file():
            pytest.fail(f"{UR10} (the shipped UR10 model) is missing")
        return load_robot(str(UR10), tip_link="tool0").with_tool((5.0, 10.0, 109.0), frame="flange")
    return load_robot(str(kr10_file), tip_link="tool0").with_tool((30.0, 20.0, 100.0), frame="flange")


def _calibrated(robot, model, estimate):
    data = simulate(make_world("realistic", robot, seed=0), n_poses=40, noise=IsotropicNoise(0.01), seed=1)
    cal = calibrate(robot, data, method="lm", model=model, estimate=estimate)
    return cal, exported_arm(cal)[0]


def _held_out(robot, n=10):
    return np.random.default_rng(5).uniform(robot.limits[:, 0], robot.limits[:, 1], (n, robot.n_joints))


def _yourdfpy_points(text, robot, q, frame):
    urdf = yourdfpy.URDF.load(io.BytesIO(text.encode()), build_scene_graph=True, load_meshes=False,
                              load_collision_meshes=False, build_collision_scene_graph=False)
    out = []
    for row in qpos(robot, q):
        urdf.update_cfg(dict(zip(robot.joint_names, row)))
        out.append(urdf.get_transform(TCP_LINK, frame)[:3, 3] * 1000.0)
    return np.array(out)


def _mujoco_points(text, robot, q, frame):
    """MuJoCo's URDF import of the file; meshes, inertials and visuals dropped from a copy (kinematics only),
    static bodies kept (fusestatic off) so calsim_tcp and the measurement frame are bodies."""
    root = ET.fromstring(text.encode())
    for link in root.findall("link"):
        for tag in ("visual", "collision", "inertial"):
            for element in link.findall(tag):
                link.remove(element)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", fusestatic="false", discardvisual="true", boundmass="1e-6", boundinertia="1e-9")
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    data = mujoco.MjData(model)
    out = []
    for row in qpos(robot, q):
        data.qpos[:] = 0.0
        for name, value in zip(robot.joint_names, row):
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(model, data)
        ref, tcp = data.body(frame), data.body(TCP_LINK)
        out.append(ref.xmat.reshape(3, 3).T @ (tcp.xpos - ref.xpos) * 1000.0)
    return np.array(out)


def _xml(element):
    """The element's XML without its tail (the whitespace after it, which an added sibling may change)."""
    copy = ET.fromstring(ET.tostring(element))
    return ET.tostring(copy)


def _elements(text):
    root = ET.fromstring(text.encode())
    return root, {(e.tag, e.get("name")): e for e in root if isinstance(e.tag, str)}


@pytest.mark.slow
@pytest.mark.parametrize("estimate", ESTIMATES, ids=["frames-known", "base-tool-estimated"])
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", ["tiago", "kr10", "ur10"])
def test_patched_urdf_keeps_the_users_file_and_its_fk_is_the_calibration(name, model, estimate, kr10_file):
    robot = _robot(name, kr10_file)
    cal, exported = _calibrated(robot, model, estimate)
    text = export_urdf(exported)
    source = Path(robot.source.partition("#")[0]).read_text()
    old_root, old = _elements(source)
    new_root, new = _elements(text)
    added = {("link", TCP_LINK), ("joint", "calsim_tcp_joint")}
    if exported.registration.any():
        added |= {("link", MEASUREMENT_LINK), ("joint", "calsim_measurement_joint")}
    old_names = {k for k in old if k[0] in ("link", "joint")}
    assert {k for k in new if k[0] in ("link", "joint")} == old_names | added  # every name kept, nothing renamed
    assert new_root.get("name") == old_root.get("name")
    changed = {j.name for j in load_robot_chain(robot).joints}
    for key, element in old.items():
        if key in added:
            continue
        if key[0] == "joint" and key[1] in changed | {_first_fixed_after(old_root, robot)}:
            rest = [_xml(c) for c in element if c.tag != "origin"]
            assert rest == [_xml(c) for c in new[key] if c.tag != "origin"]  # axis, limits, dynamics: the file's own
            continue
        assert _xml(element) == _xml(new[key]), key  # links (meshes, inertials), other joints, transmissions, gazebo
    frame = MEASUREMENT_LINK if exported.registration.any() else robot.links[0]
    assert bool(exported.registration.any()) == bool(estimate)
    q = _held_out(robot)
    want = cal.predict(robot.q_to_file(q))
    np.testing.assert_allclose(_yourdfpy_points(text, robot, q, frame), want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(_mujoco_points(text, robot, q, frame), want, rtol=0, atol=1e-9)


def load_robot_chain(robot):
    from calsim.models.urdf_chain import read_chain

    return read_chain(robot.source.partition("#")[0], robot.links[1], robot.links[0])


def _first_fixed_after(root, robot):
    """Name of the first fixed joint after the chain's last moving joint (the calibrated flange's), or None."""
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    path, link = [], robot.links[1]
    while link != robot.links[0]:
        path.append(by_child[link])
        link = path[-1].find("parent").get("link")
    path.reverse()
    last = max(k for k, j in enumerate(path) if j.get("type") != "fixed")
    return next((j.get("name") for j in path[last + 1:] if j.get("type") == "fixed"), None)


def test_tiago_export_keeps_every_name_and_its_tip_link_is_the_calibrated_flange():
    """The issue's case: the TIAGo's 111 link and joint names (56 + 55), comments and licence header all kept."""
    robot = _robot("tiago", None)
    cal, exported = _calibrated(robot, "joint-frames", ("base", "tool"))
    text = export_urdf(exported)
    source = Path(TIAGO).read_text()
    assert text.startswith(source[: source.index("<robot")])  # declaration, licence comment
    old = yourdfpy.URDF.load(TIAGO, load_meshes=False, load_collision_meshes=False, build_collision_scene_graph=False)
    new = yourdfpy.URDF.load(io.BytesIO(text.encode()), build_scene_graph=True, load_meshes=False,
                             load_collision_meshes=False, build_collision_scene_graph=False)
    assert set(old.link_map) | {TCP_LINK, MEASUREMENT_LINK} == set(new.link_map)
    assert set(old.joint_map) | {"calsim_tcp_joint", "calsim_measurement_joint"} == set(new.joint_map)
    assert len(old.link_map) + len(old.joint_map) == 111
    q = _held_out(robot, 5)
    flange = exported.frames(q)[:, -1] @ robot.flange  # the calibrated tip link, measurement frame
    for k, row in enumerate(qpos(robot, q)):
        new.update_cfg(dict(zip(robot.joint_names, row)))
        got = new.get_transform("wrist_ft_tool_link", MEASUREMENT_LINK)
        assert np.abs(got[:3, 3] * 1000.0 - flange[k, :3, 3]).max() < 1e-9
        assert np.abs(got[:3, :3] - flange[k, :3, :3]).max() < 1e-12
    want = cal.predict(robot.q_to_file(q))
    np.testing.assert_allclose(_mujoco_points(text, robot, q, MEASUREMENT_LINK), want, rtol=0, atol=1e-9)


def test_a_patched_file_patched_again_replaces_calsims_own_links(tmp_path):
    robot = _robot("tiago", None)
    _, exported = _calibrated(robot, "offsets", ("base", "tool"))
    path = tmp_path / "tiago-calibrated.urdf"
    path.write_text(export_urdf(exported))
    again = load_robot(str(path), tip_link="wrist_ft_tool_link").with_tool((20.0, -10.0, 80.0), frame="flange")
    cal, second = _calibrated(again, "offsets", ("base", "tool"))
    text = export_urdf(second)
    names = [e.get("name") for e in ET.fromstring(text.encode()) if e.tag == "link"]
    assert names.count(TCP_LINK) == 1 and names.count(MEASUREMENT_LINK) == 1
    q = _held_out(again, 5)
    np.testing.assert_allclose(_yourdfpy_points(text, again, q, MEASUREMENT_LINK), cal.predict(again.q_to_file(q)), rtol=0, atol=1e-9)


def test_compliance_is_refused_in_one_line_for_a_urdf_robot():
    robot = _robot("tiago", None)
    _, exported = _calibrated(robot, "dh+compliance", ("base", "tool"))
    with pytest.raises(InputError, match="URDF cannot express the joint compliance"):
        export_urdf(exported)


def test_a_changed_input_file_is_refused(tmp_path):
    path = tmp_path / "t.urdf"
    path.write_text(Path(TIAGO).read_text())
    robot = load_robot(str(path), tip_link="wrist_ft_tool_link")
    _, exported = _calibrated(robot, "offsets", ())
    root = ET.fromstring(Path(TIAGO).read_bytes())
    origin = next(j for j in root.findall("joint") if j.get("name") == "arm_2_joint").find("origin")
    origin.set("xyz", "0.2 0 0")  # someone edited the chain after calibrating
    path.write_text(ET.tostring(root, encoding="unicode"))
    with pytest.raises(InputError, match="not the one calibrated"):
        export_urdf(exported)
    path.unlink()
    with pytest.raises(InputError, match="not there any more"):
        export_urdf(exported)


def test_rpy_gives_back_the_rotation_at_and_near_pitch_90_degrees():
    rng = np.random.default_rng(3)
    for pitch in (np.pi / 2, -np.pi / 2, 1.570796325, np.pi / 2 - 1e-7, 0.3):
        for _ in range(20):
            r = placement([0, 0, 0, rng.uniform(-3, 3), pitch, rng.uniform(-3, 3)])[:3, :3]
            assert np.abs(placement([0, 0, 0, *rpy(r)])[:3, :3] - r).max() < 1e-15


def test_dh_preset_export_has_tool0_at_the_ros_industrial_flange_and_the_tcp_as_its_own_link():
    robot = load_robot("kr10r1420").with_tool((10.0, -20.0, 150.0), frame="flange")
    data = simulate(make_world("realistic", robot, seed=0), n_poses=30, noise=IsotropicNoise(0.01), seed=1)
    exported = exported_arm(calibrate(robot, data, method="lm", model="dh"))[0]
    assert export_urdf(exported) == arm_urdf(exported)  # a DH robot: the generated file
    nominal = yourdfpy.URDF.load(io.StringIO(urdf_text(robot)), build_scene_graph=True, load_meshes=False)
    rosi = yourdfpy.URDF.load(str(KR10), build_scene_graph=True, load_meshes=False)  # ROS-Industrial's own file
    for q in _held_out(robot, 6):
        nominal.update_cfg(q)
        rosi.update_cfg(q)  # the preset's joint variables are KUKA's axis angles, as the URDF's
        np.testing.assert_allclose(nominal.get_transform("tool0", "base_link"), rosi.get_transform("tool0", "base_link"), rtol=0, atol=1e-12)
        tcp = nominal.get_transform(TCP_LINK, "tool0")
        np.testing.assert_allclose(tcp[:3, 3] * 1000.0, [10.0, -20.0, 150.0], rtol=0, atol=1e-9)  # the offset, in tool0
        np.testing.assert_array_equal(tcp[:3, :3], np.eye(3))


@pytest.mark.slow
def test_calibrate_export_urdf_on_the_tiago_campaign_writes_the_users_file(cli, tmp_path):
    """The issue's command: every name of the input kept; the file's FK on the validation session is calsim's held-out figure."""
    folder = Path(TIAGO).parent
    out, urdf = tmp_path / "result.json", tmp_path / "tiago-calibrated.urdf"
    res = cli("calibrate", folder / "qualisys_2021-11-30_static_postures.csv", "--robot", TIAGO, "--tip-link", "wrist_ft_tool_link",
              "--point-columns", "x1,y1,z1", "--units", "m", "--angle-units", "rad", "--estimate", "base,tool", "--model", "offsets",
              "--method", "lm", "--validate", folder / "qualisys_2021-11-26_static_postures.csv", "--out", out, "--export-urdf", urdf, "--quiet")
    assert res.code == 0, res.err
    _, old = _elements(Path(TIAGO).read_text())
    _, new = _elements(urdf.read_text())
    assert set(old) <= set(new) and {("link", TCP_LINK), ("link", MEASUREMENT_LINK)} <= set(new)
    rows = list(csv.DictReader((folder / "qualisys_2021-11-26_static_postures.csv").open()))
    robot = load_robot(TIAGO, tip_link="wrist_ft_tool_link")
    q = robot.q_from_file([[float(r[n]) * (1000.0 if p else 180.0 / np.pi) for n, p in zip(robot.joint_names, robot.prismatic)] for r in rows])
    points = _yourdfpy_points(urdf.read_text(), robot, q, MEASUREMENT_LINK)
    measured = np.array([[float(r[k]) * 1000.0 for k in ("x1", "y1", "z1")] for r in rows])
    mean = float(np.mean(np.linalg.norm(points - measured, axis=1)))
    assert mean == pytest.approx(json.loads(out.read_text())["validation"]["mean_mm"], abs=1e-9)


@pytest.mark.parametrize("path, tip", [(TIAGO, "wrist_ft_tool_link"), (str(KR10), "tool0")], ids=["tiago", "kr10"])
def test_an_uncalibrated_arm_gives_back_the_input_and_its_tcp(path, tip):
    """Zero corrections: every element of the input exactly as it was (origins too); only calsim_tcp added."""
    from calsim.models.calibrated import CalibratedArm

    robot = load_robot(path, tip_link=tip).with_tool((1.0, 2.0, 3.0), frame="flange")
    text = export_urdf(CalibratedArm(robot, np.zeros((robot.n_joints, 4))))
    _, old = _elements(Path(path).read_text())
    _, new = _elements(text)
    assert set(new) - set(old) == {("link", TCP_LINK), ("joint", "calsim_tcp_joint")}
    assert all(_xml(old[k]) == _xml(new[k]) for k in old)
    urdf = yourdfpy.URDF.load(io.BytesIO(text.encode()), build_scene_graph=True, load_meshes=False,
                              load_collision_meshes=False, build_collision_scene_graph=False)
    np.testing.assert_allclose(urdf.get_transform(TCP_LINK, tip)[:3, 3] * 1000.0, [1.0, 2.0, 3.0], rtol=0, atol=1e-12)
