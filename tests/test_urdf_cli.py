"""A simulated TIAGo twin from its URDF (prismatic torso): identification reaches the predicted
noise floor, every command takes --robot FILE.urdf --tip-link NAME, and bad URDF input is one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from calsim.models import kinematics
from calsim.models.dataset import read_dataset
from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

ROOT = Path(__file__).resolve().parents[1]
TIAGO = ROOT / "data" / "real" / "tiago-mocap" / "tiago_48_schunk.urdf"
TIP = "wrist_ft_tool_link"


class _Result:
    def __init__(self, code, stdout, stderr):
        self.returncode, self.stdout, self.stderr = code, stdout, stderr


@pytest.fixture
def run(cli):
    """The app in-process (tests/conftest.py), with subprocess-like fields."""
    return lambda *args: (lambda r: _Result(r.code, r.out, r.err))(cli(*map(str, args)))


@pytest.fixture(scope="module")
def tiago():
    return load_robot(TIAGO, tip_link=TIP)


@pytest.mark.parametrize("errors,model", [("random", "dh"), ("realistic", "joint-frames")])
def test_lm_on_a_simulated_tiago_reaches_the_predicted_noise_floor(tiago, errors, model):
    """Held-out error against the truth within the 5-95 % band optim/uncertainty.py predicts (widened by 20 %)."""
    world = make_world(errors, tiago, seed=3)
    train = simulate(world, None, 40, noise=IsotropicNoise(0.01), seed=11)
    held = simulate(world, None, 200, noise=IsotropicNoise(0.01), seed=12)
    doc = calibrate(tiago, train, method="lm", model=model, validation=held).record.to_json()
    truth, predicted = doc["validation"]["truth"], doc["validation"]["predicted"]["truth"]
    low, high = predicted["mean_mm_5_95"]
    assert 0.8 * low <= truth["mean_mm"] <= 1.2 * high
    assert truth["mean_mm"] < 0.02  # the nominal TIAGo is millimetres off this world


def test_simulate_calibrate_identifiability_poses_and_export_take_a_urdf_robot(run, tmp_path):
    robot = ["--robot", TIAGO, "--tip-link", TIP]
    sim = run("simulate", *robot, "--errors", "realistic", "--poses", "30", "--noise-mm", "0.01", "--out", tmp_path / "m.csv")
    assert sim.returncode == 0, sim.stderr
    header = (tmp_path / "m.csv").read_text().splitlines()[0]
    assert header.startswith("q1_mm,q2_deg,") and header.endswith("q8_deg,x_mm,y_mm,z_mm")
    assert json.loads((tmp_path / "m.json").read_text())["robot"].endswith("tiago_48_schunk.urdf#tip=wrist_ft_tool_link")
    cal = run("calibrate", tmp_path / "m.csv", "--method", "lm", "--model", "joint-frames", "--out", tmp_path / "r.json", "--quiet")
    assert cal.returncode == 0, cal.stderr  # the sidecar's robot reference: no --robot needed
    assert json.loads((tmp_path / "r.json").read_text())["mean_mm"] < 0.03
    dh = run("calibrate", tmp_path / "m.csv", "--method", "lm", "--out", tmp_path / "d.json", "--quiet")
    assert dh.returncode == 0, dh.stderr
    calibrated = load_robot(tmp_path / "d-calibrated.toml")  # the calibrated URDF robot: torso still a slide, base kept
    data = read_dataset(tmp_path / "m.csv")
    fitted = np.linalg.norm(kinematics.positions(calibrated, np.zeros(calibrated.n_params), data.q) - data.points_mm, axis=1).mean()
    assert calibrated.joint_units[0] == "mm" and fitted == pytest.approx(json.loads((tmp_path / "d.json").read_text())["mean_mm"], rel=1e-9)
    ident = run("identifiability", *robot, "--poses", "20")
    assert ident.returncode == 0 and "rank" in ident.stdout, ident.stderr
    poses = run("poses", *robot, "--select", "12", "--from", "60", "--out", tmp_path / "p.csv")
    assert poses.returncode == 0, poses.stderr
    assert (tmp_path / "p.csv").read_text().startswith("q1_mm,q2_deg")
    mjcf = run("export-mjcf", *robot, "--errors", "realistic", "--out", tmp_path / "t.xml")
    assert mjcf.returncode == 0 and "<joint" in (tmp_path / "t.xml").read_text() and 'type="slide"' in (tmp_path / "t.xml").read_text()
    listing = run("robots", "--urdf", TIAGO, "--tip-link", TIP)
    assert listing.returncode == 0 and "torso_lift_joint" in listing.stdout and "prismatic" in listing.stdout


def test_study_with_a_urdf_robot_records_the_chain_in_study_json():
    """--robots FILE.urdf --tip-link NAME: the study definition (study.json) holds the robot reference,
    so a resumed study (``calsim study --out DIR``) loads the same chain."""
    from calsim.cli.study_cmd import study_from_options  # the grid as the command line builds it
    from calsim.models.robot import robot_ref

    values = {"robots": robot_ref(str(TIAGO), TIP), "errors": "realistic", "methods": "lm", "poses": "20", "noise": "0.01", "runs": 1}
    study = study_from_options(values)
    assert study.values("robots") == (f"{TIAGO}#tip={TIP}",)
    assert load_robot(study.values("robots")[0]).joint_names[0] == "torso_lift_joint"


def _bad_urdf(tmp_path, body: str) -> Path:
    path = tmp_path / "bad.urdf"
    path.write_text(f'<robot name="bad"><link name="a"/><link name="b"/><link name="c"/>{body}</robot>')
    return path


JOINT = '<joint name="{name}" type="{kind}"><parent link="{p}"/><child link="{c}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1"/>{extra}</joint>'


@pytest.mark.parametrize(
    "case,body,tip,message",
    [
        ("no parse", "<joint", "b", "not a URDF file"),
        ("tip missing", JOINT.format(name="j1", kind="revolute", p="a", c="b", extra="") + JOINT.format(name="j2", kind="revolute", p="b", c="c", extra=""), "zz", "no link named 'zz'"),
        ("planar", JOINT.format(name="j1", kind="planar", p="a", c="b", extra="") + JOINT.format(name="j2", kind="revolute", p="b", c="c", extra=""), "c", "planar"),
        ("floating", JOINT.format(name="j1", kind="floating", p="a", c="b", extra="") + JOINT.format(name="j2", kind="revolute", p="b", c="c", extra=""), "c", "floating"),
        ("mimic", JOINT.format(name="j1", kind="revolute", p="a", c="b", extra="") + JOINT.format(name="j2", kind="revolute", p="b", c="c", extra='<mimic joint="j1"/>'), "c", "mimics"),
    ],
)
def test_bad_urdf_input_is_one_line_exit_2_and_writes_nothing(run, tmp_path, case, body, tip, message):
    path = _bad_urdf(tmp_path, body)
    out = tmp_path / "m.csv"
    result = run("simulate", "--robot", path, "--tip-link", tip, "--poses", "5", "--out", out)
    assert result.returncode == 2, (case, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("calsim: error:") and message in lines[0], (case, lines)
    assert not out.exists() and not out.with_suffix(".json").exists()


def test_tip_link_not_below_the_base_link_is_refused(run, tmp_path):
    result = run("simulate", "--robot", TIAGO, "--tip-link", "arm_1_link", "--base-link", "arm_3_link", "--out", tmp_path / "m.csv")
    assert result.returncode == 2 and "is not below base link" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    missing = run("simulate", "--robot", TIAGO, "--out", tmp_path / "m.csv")
    assert missing.returncode == 2 and "needs --tip-link" in missing.stderr
    toml = run("simulate", "--robot", "kr10-paper", "--tip-link", "tool0", "--out", tmp_path / "m.csv")
    assert toml.returncode == 2 and "URDF" in toml.stderr
    assert not (tmp_path / "m.csv").exists()


def test_simulated_twin_with_zero_errors_measures_what_yourdfpy_computes(run, tmp_path):
    """calsim's MuJoCo world of the URDF chain, target 100 mm along the tip link's z (--tool-offset is
    in the tip link frame for a URDF robot), noise-free: equal to yourdfpy's chain of the same file."""
    yourdfpy = pytest.importorskip("yourdfpy")
    out = tmp_path / "z.csv"
    result = run("simulate", "--robot", TIAGO, "--tip-link", TIP, "--tool-offset", "0,0,100", "--errors", "zero", "--poses", "8", "--noise-mm", "0", "--out", out)
    assert result.returncode == 0, result.stderr
    data = read_dataset(out)
    reference = yourdfpy.URDF.load(str(TIAGO), load_meshes=False, load_collision_meshes=False, build_collision_scene_graph=False)
    names = load_robot(TIAGO, tip_link=TIP).joint_names
    for q, point in zip(data.q, data.points_mm):
        reference.update_cfg({n: (v / 1000.0 if i == 0 else v) for i, (n, v) in enumerate(zip(names, q))})
        pose = reference.get_transform(TIP, "base_footprint")
        assert np.abs((pose[:3, :3] @ [0.0, 0.0, 0.1] + pose[:3, 3]) * 1000.0 - point).max() < 1e-9


def test_a_degree_column_for_the_prismatic_torso_is_refused(run, tmp_path):
    out = tmp_path / "m.csv"
    assert run("simulate", "--robot", TIAGO, "--tip-link", TIP, "--errors", "zero", "--poses", "12", "--out", out).returncode == 0
    text = out.read_text().replace("q1_mm", "q1_deg", 1)
    (tmp_path / "deg.csv").write_text(text)
    result = run("calibrate", tmp_path / "deg.csv", "--robot", TIAGO, "--tip-link", TIP, "--method", "lm", "--out", tmp_path / "r.json")
    assert result.returncode == 2 and "torso_lift_joint" in result.stderr and "q1_mm" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "r.json").exists()
