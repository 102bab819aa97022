"""Model mismatch as a study axis: a sagging arm keeps the geometric calibration off the noise floor."""

import json

import numpy as np
import pytest

from calsim.cli import study_cmd  # noqa: F401  (registers the command)
from calsim.optim.studies.results import read_results


def _medians(rows, **match):
    """Median held-out error and mismatch of the rows whose columns equal ``match``."""
    picked = [r for r in rows if all(getattr(r, k) == v for k, v in match.items())]
    return len(picked), np.median([r.val_mean_mm for r in picked]), np.median([r.mismatch_mm for r in picked])


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_compliance_lifts_the_calibration_above_the_noise_floor(tmp_path, cli):
    out = tmp_path / "sag"
    res = cli("study", "--noise", "0.01", "--poses", "20", "--methods", "lm", "--compliance", "off,kr10",
              "--payload-kg", "10", "--runs", 5, "--out", out)
    assert res.code == 0, res.err
    rows = read_results(out)
    cells = json.loads((out / "summary.json").read_text())["cells"]
    floors = {c["params"]["compliance"]: c["floor_mm"] for c in cells}
    # the predicted floor of this configuration against docs/design.md's independent 0.012 mm
    assert floors["off"] == floors["kr10"] and abs(floors["off"] / 0.012 - 1) < 0.2
    floor = floors["off"]
    n_off, off, mismatch_off = _medians(rows, compliance="off")
    n_on, on, mismatch_on = _medians(rows, compliance="kr10")
    assert n_off == n_on == 5
    # rigid arm: the geometric model is exact and lm reaches the floor
    assert 0.6 * floor < off < 1.5 * floor and mismatch_off < 1e-9
    # a KR10-class arm with 10 kg sags some 0.6 mm; calibration absorbs only part of it
    assert 0.2 < mismatch_on < 2.0
    assert on > 10 * floor and on < mismatch_on
    section = (out / "summary.md").read_text().split("## Non-geometric effects")[1]
    line = f"| kr10 | 10 | 0 | 0 | lm | 0.01 | 20 | {on:.3g} | {off:.3g} | {floor:.3g} | {on - floor:.3g} |"
    assert line in section
    assert f"{on:.4g}" in res.out and "compliance kr10 payload 10 kg" in res.out


def test_backlash_and_encoder_steps_are_study_axes(tmp_path, cli):
    out = tmp_path / "joints"
    res = cli("study", "--noise", "0", "--poses", "20", "--methods", "lm", "--backlash-deg", "0,0.02",
              "--encoder-step-deg", "0,0.01", "--runs", 1, "--out", out, "--quiet")
    assert res.code == 0, res.err
    rows = {(r.backlash_deg, r.encoder_step_deg): r for r in read_results(out)}
    assert len(rows) == 4
    exact = rows[(0.0, 0.0)]
    assert exact.mismatch_mm < 1e-9 and exact.val_mean_mm < 0.005
    for key in ((0.02, 0.0), (0.0, 0.01), (0.02, 0.01)):
        assert rows[key].mismatch_mm > 0.01 and rows[key].val_mean_mm > 5 * exact.val_mean_mm
    # the dead band is a bigger error than a step of half its size
    assert rows[(0.02, 0.0)].mismatch_mm > rows[(0.0, 0.01)].mismatch_mm


def test_held_out_truth_is_where_the_arm_really_is():
    """The study scores against noise-free held-out points: for a rigid arm that is exactly
    optim.metrics.truth_errors; for a sagging arm too, now that the simulation records where the
    sagging arm was (sim/campaign.py ``true_points_mm``), where the DH table alone misses the sag."""
    from calsim.models.error_sets import make_error_table
    from calsim.models.robot import load_robot
    from calsim.optim.metrics import position_errors, truth_errors
    from calsim.sim.compliance import KR10
    from calsim.sim.joint_effects import JointEffects
    from calsim.sim.noise import IsotropicNoise
    from calsim.sim.campaign import simulate

    robot = load_robot("kr10-paper")
    table = make_error_table("table2", 6)
    x = np.random.default_rng(1).uniform(-0.01, 0.01, 24)
    rigid = simulate(robot, table, 50, noise=IsotropicNoise(0.0), seed=2)
    np.testing.assert_allclose(position_errors(robot, x, rigid), truth_errors(robot, x, rigid), atol=1e-6)
    sagging = simulate(robot, table, 50, noise=IsotropicNoise(0.0), seed=2, effects=JointEffects(compliance=KR10))
    np.testing.assert_allclose(position_errors(robot, x, sagging), truth_errors(robot, x, sagging), atol=1e-6)
    from calsim.models import kinematics

    rigid_truth = kinematics.positions(robot, table.reshape(-1), sagging.q)  # the DH table alone, at the recorded angles
    assert np.linalg.norm(sagging.points_mm - rigid_truth, axis=1).mean() > 0.1  # mm: the sag such a truth would miss


@pytest.mark.slow  # a statistical check over ~5 s: `python -m pytest -m slow` (CI runs it)
def test_the_predicted_floor_matches_repeated_runs_on_another_robot_and_tool(tmp_path, cli):
    """The floor is per configuration: kr10r1420 with an off-axis target identifies 22 quantities,
    not 19, so the kr10-paper figure would be wrong for it; repeated lm runs must sit on it."""
    out = tmp_path / "floor"
    res = cli("study", "--robots", "kr10r1420", "--tool-offsets", "30,20,100", "--noise", "0.01", "--poses", "20,50",
              "--methods", "lm", "--runs", 12, "--quiet", "--out", out)
    assert res.code == 0, res.err
    cells = json.loads((out / "summary.json").read_text())["cells"]
    assert len(cells) == 2
    for cell in cells:
        ratio = cell["val_mean_mm"]["median"] / cell["floor_mm"]
        assert 0.8 < ratio < 1.25, (cell["params"]["poses"], ratio)
    by_n = {c["params"]["poses"]: c["floor_mm"] for c in cells}
    assert by_n[50] < 0.75 * by_n[20]  # more poses, lower floor
