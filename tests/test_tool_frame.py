"""Target offsets in the manufacturer's flange frame (KUKA $TOOL / ROS tool0) against the URDF chain."""

import math

import numpy as np
import pytest

from calsim.models import kinematics as K
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot, parse_robot

# ROS-Industrial kuka_kr10_support, kr10r1420_macro.xacro: joint origins (mm) and axes in KUKA axis
# angles, then flange (identity on link_6) and tool0 = flange turned by rpy (0, 90 deg, 0).
URDF_CHAIN = [
    ((0, 0, 450), (0, 0, -1)),
    ((150, 0, 0), (0, 1, 0)),
    ((610, 0, 0), (0, 1, 0)),
    ((0, 0, 20), (-1, 0, 0)),
    ((660, 0, 0), (0, 1, 0)),
    ((80, 0, 0), (-1, 0, 0)),
]


def _rot(axis, angle):
    axis = np.asarray(axis, dtype=float)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _tool0_point(q_row, p_tool0):
    rot, pos = np.eye(3), np.zeros(3)
    for (origin, axis), angle in zip(URDF_CHAIN, q_row):
        pos = pos + rot @ np.array(origin, dtype=float)
        rot = rot @ _rot(axis, angle)
    rot = rot @ _rot((0, 1, 0), math.pi / 2)  # flange -> tool0
    return pos + rot @ np.asarray(p_tool0, float)


def test_flange_frame_offset_is_the_urdf_tool0_point(rng):
    p = (30.0, -20.0, 100.0)
    robot = load_robot("kr10r1420").with_tool(p, "flange")
    assert robot.tool_offset_mm == (-30.0, 20.0, 100.0)  # (x, y, z) in tool0 is (-x, -y, z) in DH frame 6
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (100, 6))
    expected = [_tool0_point(row, p) for row in q]
    np.testing.assert_allclose(K.positions(robot, np.zeros(24), q), expected, atol=1e-9)
    unconverted = K.positions(load_robot("kr10r1420").with_tool(p), np.zeros(24), q)
    assert np.linalg.norm(unconverted - expected, axis=1).max() == pytest.approx(2 * math.hypot(30, 20), rel=1e-9)


def test_robot_file_with_a_flange_frame_target_reads_and_round_trips():
    text = load_robot("kr10r1420").to_toml().replace('frame = "dh"\noffset_mm = [0.0, 0.0, 0.0]', 'frame = "flange"\noffset_mm = [1.0, 2.0, 3.0]')
    robot = parse_robot(text)
    assert robot.tool_offset_mm == (-1.0, -2.0, 3.0)
    assert parse_robot(robot.to_toml()) == robot
    assert load_robot("kr10-paper").flange_rotation is None  # the paper's preset: DH frame only


@pytest.mark.parametrize(
    "tool, message",
    [
        ('frame = "flange"\noffset_mm = [1.0, 2.0, 3.0]', "no [tool] flange_rotation"),
        ('frame = "tcp"', "frame must be one of dh, flange"),
        ("flange_rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]", "3x3 rotation"),
        ("flange_rotation = [[1.0, 0.0], [0.0, 1.0]]", "3x3 rotation"),
        ("offset = [1.0, 2.0, 3.0]", "unknown key(s) in [tool]: offset"),
    ],
)
def test_bad_tool_tables_are_rejected(tool, message):
    text = load_robot("kr10-paper").to_toml().split("[tool]")[0] + "[tool]\n" + tool + "\n"
    with pytest.raises(InputError, match=message.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
        parse_robot(text)


def test_cli_tool_frame_flange_simulates_the_tool0_target(cli, tmp_path):
    out = tmp_path / "m.csv"
    res = cli("simulate", "--robot", "kr10r1420", "--errors", "zero", "--noise-mm", 0, "--poses", 5, "--tool-offset", "30,-20,100", "--tool-frame", "flange", "--out", out)
    assert res.code == 0, res.err
    from calsim.models.dataset import read_dataset

    ds = read_dataset(out)
    np.testing.assert_allclose(ds.points_mm, [_tool0_point(row, (30, -20, 100)) for row in ds.q], atol=1e-6)
    assert ds.meta["tool_offset_mm"] == [-30.0, 20.0, 100.0]  # the sidecar holds DH frame J


@pytest.mark.parametrize(
    "args, message",
    [
        (("simulate", "--robot", "kr10-paper", "--tool-offset", "1,2,3", "--tool-frame", "flange"), "has no [tool] flange_rotation"),
        (("simulate", "--robot", "kr10r1420", "--tool-frame", "flange"), "give --tool-offset too"),
        (("simulate", "--robot", "kr10r1420", "--tool-offset", "1,2,3", "--tool-frame", "tcp"), "unknown tool frame 'tcp'"),
        (("run", "--method", "lm", "--tool-offset", "1,2,3", "--tool-frame", "flange"), "has no [tool] flange_rotation"),
    ],
)
def test_a_frame_the_robot_has_no_rotation_for_is_one_line(cli, tmp_path, args, message):
    target = tmp_path / ("m.csv" if args[0] == "simulate" else "run")
    res = cli(*args, "--out", target)
    assert res.code == 2 and message in res.err and len(res.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_cli_targets_in_the_flange_frame_are_converted(cli, tmp_path):
    out = tmp_path / "m.csv"
    res = cli("simulate", "--robot", "kr10r1420", "--errors", "zero", "--noise-mm", 0, "--poses", 4, "--targets", "30,-20,100;0,50,60", "--tool-frame", "flange", "--out", out)
    assert res.code == 0, res.err
    from calsim.models.dataset import read_dataset

    ds = read_dataset(out)
    assert ds.meta["tool_offsets_mm"] == [[-30.0, 20.0, 100.0], [0.0, -50.0, 60.0]]
    expected = [_tool0_point(row, p) for row in ds.q[::2] for p in ((30, -20, 100), (0, 50, 60))]
    np.testing.assert_allclose(ds.points_mm, expected, atol=1e-6)
