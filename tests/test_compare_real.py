"""``calsim compare`` on a measured campaign: a small slice of the IPA UR10's session B (issue 28 item 8).

The tracker measures in its own frame and the probe's point is unknown, so the comparison needs
calsim calibrate's ``--estimate base,tool``, a URDF robot (``--tip-link``) and the file's column
options. LM's answer is checked against an independent numpy / scipy fit of the same model
(tests/ur10_reference.py), its held-out error through the fitted frames likewise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ur10_reference as reference  # noqa: E402
from audit_support import assert_clean_refusal  # noqa: E402

DATA = Path(__file__).resolve().parent.parent / "data" / "real" / "ipa-ur10"
SESSION_B = DATA / "Series_B" / "measurements_joint_configurations.csv"
URDF = DATA / "nominal" / "ur10_robot.urdf"
POINTS = "measurement_x,measurement_y,measurement_z"
ROBOT = ["--robot", URDF, "--tip-link", "tool0", "--point-columns", POINTS, "--units", "mm", "--angle-units", "rad"]
FRAMES = ["--estimate", "base,tool", "--tool-offset", "0,0,93", "--tool-frame", "flange"]


@pytest.fixture(scope="module")
def split(tmp_path_factory) -> tuple[Path, Path]:
    """Every 25th pose of B from the first (60) to fit, every 25th from the 13th (60) held out; bytes as shipped."""
    folder = tmp_path_factory.mktemp("ur10")
    lines = SESSION_B.read_bytes().split(b"\r\n")
    body = [line for line in lines[1:] if line]
    fit, test = folder / "fit.csv", folder / "test.csv"
    fit.write_bytes(b"\r\n".join([lines[0], *body[0::25]]) + b"\r\n")
    test.write_bytes(b"\r\n".join([lines[0], *body[12::25]]) + b"\r\n")
    return fit, test


def _read(path: Path):
    return read_dataset(path, robot=load_robot(URDF, tip_link="tool0"), columns=Columns.parse(point_columns=POINTS, angle_units="rad"))


def _compare(cli, out: Path, split, *extra):
    fit, test = split
    res = cli("compare", "--data", fit, "--validate", test, *ROBOT, *FRAMES, "--quiet", "--out", out, *extra)
    assert res.code == 0, res.err
    doc = json.loads((out / "compare.json").read_text())
    return {m["method"]: m for m in doc["methods"]}


def test_lm_in_compare_is_the_independent_fit_of_a_real_slice(tmp_path, cli, split):
    """LM's eq. (1) and held-out mean on the tracker's data equal those of scipy's DH + base + tool fit."""
    fit, test = (_read(p) for p in split)
    geometry, registration = reference.full_dh(fit.q, fit.points_mm)

    def errors(data):
        return np.linalg.norm(reference._predict(registration, data.q, geometry) - data.points_mm, axis=1)

    rows = _compare(cli, tmp_path / "cmp", split, "--methods", "lm", "--runs", "1")
    assert rows["lm"]["fitness_mean"] == pytest.approx(errors(fit).sum(), rel=1e-6)
    # scored through the fitted tracker frame: in the robot's base frame it would be metres off
    assert rows["lm"]["validation_mean_mm"] == pytest.approx(errors(test).mean(), rel=1e-4)
    assert rows["lm"]["validation_mean_mm"] < 1.0


def test_registration_only_compare_is_the_independent_registration(tmp_path, cli, split):
    """--fix '*' holds the arm at nominal: LM fits the 9 frame numbers only, as scipy's registration does."""
    fit, _ = (_read(p) for p in split)
    x, _ = reference.register(fit.q, fit.points_mm)
    expected = np.linalg.norm(reference._predict(x, fit.q) - fit.points_mm, axis=1).sum()
    rows = _compare(cli, tmp_path / "reg", split, "--methods", "lm", "--runs", "1", "--fix", "*")
    assert rows["lm"]["fitness_mean"] == pytest.approx(expected, rel=1e-6)


def test_swarm_on_real_slice_same_seed_same_result(tmp_path, cli, split):
    """Two compares of a swarm with the frame blocks at the same seeds give the same fitness and held-out figures bit for bit."""
    args = ("--methods", "pso-aco", "--runs", "2", "--budget", "2000")
    first, second = (_compare(cli, tmp_path / name, split, *args)["pso-aco"] for name in ("a", "b"))
    assert first["fitness_runs"] == second["fitness_runs"]
    assert first["validation_mean_mm"] == second["validation_mean_mm"]
    assert first["fitness_runs"][0] != first["fitness_runs"][1]  # the runs' seeds differ


def test_bound_options_widen_the_swarm_box(tmp_path, cli, split):
    """--bound-mm / --bound-rad change the box the swarms search (a different answer at the same seed)."""
    args = ("--methods", "pso", "--runs", "1", "--budget", "2000")
    seed_box = _compare(cli, tmp_path / "a", split, *args)["pso"]["fitness_mean"]
    wide_box = _compare(cli, tmp_path / "b", split, *args, "--bound-mm", "2", "--bound-rad", "0.01")["pso"]["fitness_mean"]
    assert seed_box != wide_box


@pytest.mark.parametrize(("extra", "expected"), [
    (["--estimate", "elbow"], "cannot estimate elbow"),
    (["--bound-mm", "0"], "--bound-mm must be finite and positive"),
])
def test_bad_frame_options_refused_in_one_line(tmp_path, cli, split, extra, expected):
    fit, _ = split
    out = tmp_path / "cmp"
    res = cli("compare", "--data", fit, *ROBOT, "--methods", "lm", "--runs", "1", "--out", out, *extra)
    assert_clean_refusal(res, expected)
    assert not out.exists()


def test_tip_link_without_robot_refused(tmp_path, cli, split):
    fit, _ = split
    res = cli("compare", "--data", fit, "--tip-link", "tool0", "--methods", "lm", "--runs", "1")
    assert_clean_refusal(res, "--tip-link / --base-link need --robot")


def test_reregistration_on_session_a_is_the_independent_one(split):
    """docs/scripts/compare_ur10.py's check on A: the arm fitted on B kept, base and tool refitted on 30 poses of A, as scipy does it."""
    sys.path.insert(0, str(DATA.parents[2] / "docs" / "scripts"))
    import compare_ur10 as script

    from calsim.optim.calibration import identify
    from calsim.optim.problem import Problem

    fit, _ = (_read(p) for p in split)
    session_a = _read(DATA / "Series_A" / "measurements_grid.csv")
    on_a, test_on_a = np.arange(0, session_a.n, 397)[:30], np.arange(200, session_a.n, 397)
    arm = load_robot(URDF, tip_link="tool0").with_tool(np.array([0.0, 0.0, 93.0]))  # the flange's z is DH frame 6's
    problem = Problem.from_dataset(arm, fit, estimate=script.ESTIMATE)
    x = identify(problem, "lm", 0).x
    errors = script.reregister(arm, x, problem.n_model, script.rows(session_a, on_a), script.rows(session_a, test_on_a))

    geometry, _ = reference.full_dh(fit.q, fit.points_mm)
    registration, _ = reference.register(session_a.q[on_a], session_a.points_mm[on_a], geometry)
    expected = reference.rms(session_a.q[test_on_a], session_a.points_mm[test_on_a], geometry, registration)
    assert script.rms(errors) == pytest.approx(expected, rel=1e-4)
    assert len(errors) == len(test_on_a)
