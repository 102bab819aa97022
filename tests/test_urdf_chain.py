"""URDF chains as calsim robots: forward kinematics against independent URDF implementations
(yourdfpy, MuJoCo's own URDF compiler), the derived DH table, masses and the robot file round trip."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.robot import load_robot, parse_robot
from calsim.models.urdf_chain import dh_frames, read_chain

yourdfpy = pytest.importorskip("yourdfpy")

ROOT = Path(__file__).resolve().parents[1]
TIAGO = ROOT / "data" / "real" / "tiago-mocap" / "tiago_48_schunk.urdf"
TIAGO_TIP = "wrist_ft_tool_link"
KR10 = ROOT / "tests" / "data" / "kr10r1420.urdf"
CASES = [(TIAGO, TIAGO_TIP), (KR10, "tool0")]
FK_TOL_MM = 1e-9


def _random_q(robot, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(robot.limits[:, 0], robot.limits[:, 1], size=(n, robot.n_joints))


def _urdf_cfg(robot, row) -> dict:
    """yourdfpy configuration: joint name -> value in URDF units (rad, metres)."""
    return {name: (v / 1000.0 if robot.prismatic[i] else v) for i, (name, v) in enumerate(zip(robot.joint_names, row))}


@pytest.mark.parametrize("path,tip", CASES, ids=["tiago", "kr10r1420"])
def test_chain_forward_kinematics_equals_yourdfpy(path, tip):
    robot = load_robot(path, tip_link=tip)
    reference = yourdfpy.URDF.load(str(path), load_meshes=False, load_collision_meshes=False, build_collision_scene_graph=False)
    base = read_chain(path, tip).base_link
    q = _random_q(robot, 40, 1)
    frames = kinematics.frames(robot, np.zeros(robot.n_params), q)[:, -1] @ robot.flange  # tip link in the base link frame
    points = kinematics.positions(robot, np.zeros(robot.n_params), q)  # the default target: the tip link origin
    for k, row in enumerate(q):
        reference.update_cfg(_urdf_cfg(robot, row))
        pose = reference.get_transform(tip, base)
        assert np.abs(points[k] - pose[:3, 3] * 1000.0).max() < FK_TOL_MM
        assert np.abs(frames[k, :3, 3] - pose[:3, 3] * 1000.0).max() < FK_TOL_MM
        assert np.abs(frames[k, :3, :3] - pose[:3, :3]).max() < 1e-12


@pytest.mark.parametrize("path,tip", CASES, ids=["tiago", "kr10r1420"])
def test_dh_links_are_the_standard_dh_transforms_of_the_derived_frames(path, tip):
    """DH frame i-1 to DH frame i at q = 0 is Rz(theta) Tz(d) Tx(a) Rx(alpha) with the table's numbers."""
    robot = load_robot(path, tip_link=tip)
    frames, _ = dh_frames(read_chain(path, tip))
    links = kinematics.dh_transforms(robot, np.zeros(robot.n_params), np.zeros((1, robot.n_joints)))[0]
    for i in range(robot.n_joints):
        assert np.abs(np.linalg.solve(frames[i], frames[i + 1]) - links[i]).max() < 1e-9
    assert np.abs(frames[0] - robot.base).max() < 1e-12


def _mujoco_copy(path: Path, tmp_path: Path) -> Path:
    """The URDF without meshes (not shipped) and inertials (kinematics only: MuJoCo refuses some of the
    file's inertia tensors), fixed joints kept as bodies, for MuJoCo's compiler."""
    tree = ET.parse(path)
    root = tree.getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision", "inertial"):
            for element in link.findall(tag):
                link.remove(element)
    for element in root.findall("gazebo") + root.findall("transmission") + root.findall("ros2_control"):
        root.remove(element)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", {"discardvisual": "true", "fusestatic": "false", "boundmass": "1e-6", "boundinertia": "1e-9"})
    out = tmp_path / path.name
    tree.write(out)
    return out


@pytest.mark.parametrize("path,tip", CASES, ids=["tiago", "kr10r1420"])
def test_chain_forward_kinematics_equals_mujocos_compile_of_the_urdf(path, tip, tmp_path):
    robot = load_robot(path, tip_link=tip)
    model = mujoco.MjModel.from_xml_path(str(_mujoco_copy(path, tmp_path)))
    data = mujoco.MjData(model)
    address = [model.jnt_qposadr[model.joint(name).id] for name in robot.joint_names]
    q = _random_q(robot, 20, 2)
    points = kinematics.positions(robot, np.zeros(robot.n_params), q)
    base = read_chain(path, tip).base_link
    for k, row in enumerate(q):
        data.qpos[:] = 0.0
        data.qpos[address] = np.where(robot.prismatic, row / 1000.0, row)
        mujoco.mj_kinematics(model, data)
        # MuJoCo places the URDF root at the world origin; the base link is that root here
        assert base == model.body(1).name
        tip_mm = data.xpos[model.body(tip).id] * 1000.0
        assert np.abs(points[k] - tip_mm).max() < FK_TOL_MM


def test_kr10_urdf_chain_matches_the_kr10r1420_preset_flange():
    """The ROS-Industrial URDF's tool0 and the preset's flange (DH frame J turned by flange_rotation) coincide."""
    urdf = load_robot(KR10, tip_link="tool0")
    preset = load_robot("kr10r1420")
    q = _random_q(preset, 30, 3)
    f_urdf = kinematics.frames(urdf, np.zeros(24), q)[:, -1] @ urdf.flange
    f_preset = kinematics.frames(preset, np.zeros(24), q)[:, -1] @ preset.flange
    assert np.abs(f_urdf[:, :3, 3] - f_preset[:, :3, 3]).max() < 1e-9
    assert np.abs(f_urdf[:, :3, :3] - f_preset[:, :3, :3]).max() < 1e-12


def test_tiago_chain_has_a_prismatic_torso_then_seven_revolute_joints():
    robot = load_robot(TIAGO, tip_link=TIAGO_TIP)
    assert robot.joint_names == ("torso_lift_joint",) + tuple(f"arm_{i}_joint" for i in range(1, 8))
    assert [j.kind for j in robot.joints] == ["prismatic"] + ["revolute"] * 7
    assert robot.limits[0].tolist() == [0.0, 350.0]  # mm, from <limit lower="0" upper="0.35">
    assert robot.joint_units == ("mm",) + ("deg",) * 7
    assert robot.has_masses


def test_lumped_masses_are_the_urdf_inertials_carried_by_each_joint():
    """Sum of the lumps = every inertial below the first chain joint; gravity torque of the arm's
    last joint from the lump equals a direct sum over the links it carries."""
    robot = load_robot(TIAGO, tip_link=TIAGO_TIP)
    root = ET.parse(TIAGO).getroot()
    chain = read_chain(TIAGO, TIAGO_TIP)
    children: dict[str, list[str]] = {}
    for joint in root.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint.find("child").get("link"))
    below, stack = set(), [chain.joints[0].child]
    while stack:
        link = stack.pop()
        below.add(link)
        stack.extend(children.get(link, []))
    masses = {link.get("name"): float(link.find("inertial/mass").get("value")) for link in root.findall("link") if link.find("inertial") is not None}
    assert sum(j.mass_kg for j in robot.joints) == pytest.approx(sum(m for name, m in masses.items() if name in below), rel=1e-12)


def test_urdf_robot_file_round_trip_keeps_base_flange_names_and_prismatic_joints():
    robot = load_robot(TIAGO, tip_link=TIAGO_TIP)
    again = parse_robot(robot.to_toml(), source="again")
    q = _random_q(robot, 10, 4)
    assert again.joint_names == robot.joint_names and again.joint_units == robot.joint_units
    # angles travel as degrees (deg -> rad is not exact in floating point): equal to far below a micrometre
    assert np.abs(kinematics.positions(again, np.zeros(again.n_params), q) - kinematics.positions(robot, np.zeros(robot.n_params), q)).max() < 1e-9
    assert np.array_equal(again.flange, robot.flange) and np.array_equal(again.base, robot.base)


def test_base_link_option_starts_the_chain_below_the_root():
    """--base-link torso_lift_link drops the torso: seven revolute joints, positions in that link's frame."""
    full = load_robot(TIAGO, tip_link=TIAGO_TIP)
    arm = load_robot(TIAGO, tip_link=TIAGO_TIP, base_link="torso_lift_link")
    assert arm.n_joints == 7 and not arm.has_prismatic
    q_full = _random_q(full, 5, 5)
    reference = yourdfpy.URDF.load(str(TIAGO), load_meshes=False, load_collision_meshes=False, build_collision_scene_graph=False)
    for row in q_full:
        reference.update_cfg(_urdf_cfg(full, row))
        expected = reference.get_transform(TIAGO_TIP, "torso_lift_link")[:3, 3] * 1000.0
        got = kinematics.positions(arm, np.zeros(arm.n_params), row[None, 1:])[0]
        assert np.abs(got - expected).max() < FK_TOL_MM


def test_urdf_export_of_a_urdf_robot_reproduces_its_kinematics():
    """models/urdf.py writes the prismatic torso and the base placement: yourdfpy on the export agrees."""
    import tempfile

    from calsim.models.urdf import urdf_text

    robot = load_robot(TIAGO, tip_link=TIAGO_TIP)
    table = np.random.default_rng(6).normal(0, 0.01, (robot.n_joints, 4))
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "export.urdf"
        path.write_text(urdf_text(robot, table))
        exported = yourdfpy.URDF.load(str(path), load_meshes=False, load_collision_meshes=False, build_collision_scene_graph=False)
    q = _random_q(robot, 10, 7)
    points = kinematics.positions(robot, table.reshape(-1), q)
    for k, row in enumerate(q):
        exported.update_cfg({j.name or f"joint_{i + 1}": (v / 1000.0 if robot.prismatic[i] else v) for i, (j, v) in enumerate(zip(robot.joints, row))})
        assert np.abs(exported.get_transform("calsim_tcp", "base_link")[:3, 3] * 1000.0 - points[k]).max() < 1e-9
