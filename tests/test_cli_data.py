"""`calsim simulate`, `robots`, `export-mjcf` from the command line, including bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest

from calsim.models.dataset import read_dataset
from calsim.models.error_sets import TABLE2


def test_simulate_writes_csv_and_sidecar_as_designed(cli, tmp_path):
    out = tmp_path / "m.csv"
    res = cli("simulate", "--robot", "kr10-paper", "--errors", "table2", "--poses", 20, "--noise-mm", 0.01, "--seed", 0, "--out", out)
    assert res.code == 0, res.err
    ds = read_dataset(out, n_joints=6)
    assert ds.n == 20
    meta = json.loads((tmp_path / "m.json").read_text())
    assert meta["robot"] == "kr10-paper" and meta["seed"] == 0
    assert meta["noise"] == {"model": "isotropic", "sigma_mm": 0.01}
    assert meta["tool_offset_mm"] == [0.0, 0.0, 0.0]
    assert np.array_equal(np.array(meta["true_error_table"]), TABLE2)


def test_simulate_is_reproducible_bit_for_bit(cli, tmp_path):
    for name in ("a", "b"):
        assert cli("simulate", "--noise-model", "tracker", "--seed", 3, "--out", tmp_path / f"{name}.csv").code == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


@pytest.mark.parametrize(
    "args",
    [
        ["--robot", "no-such-arm"],
        ["--poses", "0"],
        ["--poses", "-3"],
        ["--noise-mm", "-0.1"],
        ["--errors", "bogus"],
        ["--noise-model", "fancy"],
        ["--tool-offset", "1,2"],
        ["--margin-deg", "400"],
    ],
)
def test_bad_simulate_input_gives_one_line_and_exit_2_and_no_file(cli, tmp_path, args):
    out = tmp_path / "m.csv"
    res = cli("simulate", "--out", out, *args)
    assert res.code == 2
    assert len(res.err.strip().splitlines()) == 1 and "error" in res.err
    assert list(tmp_path.iterdir()) == []


def test_malformed_robot_file_is_rejected(cli, tmp_path):
    robot = tmp_path / "r.toml"
    robot.write_text("name = 'r'\n[[joint]]\na_mm = 1.0\n")
    res = cli("simulate", "--robot", robot, "--out", tmp_path / "m.csv")
    assert res.code == 2 and "at least two" in res.err
    assert not (tmp_path / "m.csv").exists()


def test_missing_output_folders_are_created(cli, tmp_path):
    """Issue 17: `--out a/b/m.csv` was refused ("does not exist"); the folders are made when written."""
    res = cli("simulate", "--out", tmp_path / "a" / "b" / "m.csv")
    assert res.code == 0, res.err
    assert (tmp_path / "a" / "b" / "m.csv").is_file() and (tmp_path / "a" / "b" / "m.json").is_file()


def test_an_output_folder_that_cannot_be_created_fails_before_any_work(cli, tmp_path):
    (tmp_path / "f").write_text("a file\n")
    res = cli("simulate", "--out", tmp_path / "f" / "b" / "m.csv")
    assert res.code == 2 and "is a file" in res.err and len(res.err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


def test_a_failed_write_removes_the_folders_it_created(tmp_path, monkeypatch):
    from calsim.files import outputs
    from calsim.files.exceptions import InputError

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs, "partial_path", lambda target: full())
    with pytest.raises(InputError, match="No space left on device"):
        outputs.write_files({tmp_path / "a" / "b" / "r.json": "{}"})
    assert list(tmp_path.iterdir()) == []


def test_console_script_prints_no_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "calsim.cli.main", "simulate", "--poses", "abc", "--out", str(tmp_path / "m.csv")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_robots_lists_both_presets(cli):
    res = cli("robots")
    assert res.code == 0 and "kr10-paper" in res.out and "kr10r1420" in res.out


def test_export_mjcf_writes_a_loadable_model(cli, tmp_path):
    import mujoco

    out = tmp_path / "arm.xml"
    assert cli("export-mjcf", "--robot", "kr10r1420", "--errors", "table2", "--out", out).code == 0
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.njnt == 6 and model.nsite == 1


# The shipped files were written in another environment (other numpy / MuJoCo / compiler builds):
# their numbers agree to the last digits only. Tolerances: joint angles 1e-12 deg, measured points
# 1e-9 mm (measured with numpy 2.4.6 / mujoco 4.1.0 against the shipped files: up to 9.1e-13 mm; joints identical),
# six orders below the 0.01 mm noise. Bit-identity is promised within one environment only
# (test_simulate_is_reproducible_bit_for_bit, test_shipped_commands_are_bit_identical_run_twice).
SHIPPED_Q_ATOL_DEG = 1e-12
SHIPPED_POINTS_ATOL_MM = 1e-9
SHIPPED = [("table2-n20", 20, 0, 0), ("table2-n20-val", 200, 0, 1), ("table2-n20-noise10um", 20, 0.01, 0), ("table2-n20-noise10um-val", 200, 0.01, 1)]


@pytest.mark.parametrize("name, poses, noise, seed", SHIPPED)
def test_shipped_datasets_are_reproduced_by_their_commands(cli, tmp_path, name, poses, noise, seed):
    from pathlib import Path

    data = Path(__file__).resolve().parent.parent / "data"
    out = tmp_path / f"{name}.csv"
    assert cli("simulate", "--errors", "table2", "--poses", poses, "--noise-mm", noise, "--seed", seed, "--out", out).code == 0
    made, shipped = read_dataset(out), read_dataset(data / f"{name}.csv")
    assert out.read_text().splitlines()[0] == (data / f"{name}.csv").read_text().splitlines()[0]
    assert made.q_deg.shape == shipped.q_deg.shape and made.points_mm.shape == shipped.points_mm.shape
    np.testing.assert_allclose(made.q_deg, shipped.q_deg, rtol=0, atol=SHIPPED_Q_ATOL_DEG)
    np.testing.assert_allclose(made.points_mm, shipped.points_mm, rtol=0, atol=SHIPPED_POINTS_ATOL_MM)
    assert json.loads(out.with_suffix(".json").read_text()) == json.loads((data / f"{name}.json").read_text())


def test_shipped_commands_are_bit_identical_run_twice(cli, tmp_path):
    name, poses, noise, seed = SHIPPED[2]
    for run in ("a", "b"):
        args = ("simulate", "--errors", "table2", "--poses", poses, "--noise-mm", noise, "--seed", seed)
        assert cli(*args, "--out", tmp_path / f"{run}.csv").code == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_simulate_refuses_given_poses_outside_the_joint_limits(cli, tmp_path):
    poses = tmp_path / "p.csv"
    poses.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n0,-90,90,0,0,0\n0,100,0,0,0,0\n")  # A2 = 100 > 35
    res = cli("simulate", "--poses-from", poses, "--out", tmp_path / "m.csv")
    assert res.code == 2 and "outside the joint limits" in res.err and not (tmp_path / "m.csv").exists()


def test_simulate_measures_a_compliant_arm_with_a_payload(cli, tmp_path):
    """Issue 17: the README says every error set composes with compliance and payload; simulate now takes them."""
    from calsim.models.error_sets import make_world
    from calsim.models.robot import load_robot
    from calsim.sim.campaign import simulate
    from calsim.sim.compliance import KR10
    from calsim.sim.joint_effects import JointEffects
    from calsim.sim.noise import IsotropicNoise

    args = ["simulate", "--errors", "realistic", "--poses", 12, "--noise-mm", 0.01, "--seed", 4]
    assert cli(*args, "--out", tmp_path / "rigid.csv").code == 0
    res = cli(*args, "--compliance", "kr10", "--payload-kg", 7.5, "--encoder-step-deg", 0.001, "--out", tmp_path / "sag.csv")
    assert res.code == 0, res.err
    sag, rigid = read_dataset(tmp_path / "sag.csv"), read_dataset(tmp_path / "rigid.csv")
    effects = JointEffects(0.001, 0.0, KR10.with_payload(7.5))
    want = simulate(make_world("realistic", load_robot("kr10-paper"), seed=0), None, 12, noise=IsotropicNoise(0.01), seed=4, effects=effects)
    assert np.array_equal(sag.points_mm, want.points_mm) and np.array_equal(sag.q_deg, want.q_deg)
    shift = np.linalg.norm(sag.points_mm - rigid.points_mm, axis=1)
    assert 0.05 < np.median(shift) < 5.0  # a KR10-class sag under 7.5 kg: tenths of a millimetre
    assert json.loads((tmp_path / "sag.json").read_text())["joint_effects"]["compliance"]["payload_kg"] == 7.5
