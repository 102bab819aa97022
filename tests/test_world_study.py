"""Studies on worlds: the errors axis takes realistic[:SEED], runs measure the World, and the
mismatch of a world no DH table holds is what the best DH fit leaves (docs/studies.md)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from calsim.cli import study_cmd  # noqa: F401  (registers the command)
from calsim.models import error_sets as es
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.models.world import World
from calsim.optim.studies import runner
from calsim.optim.studies.results import read_results
from calsim.optim.studies.spec import build_study, expand, world_of
from cross_env import assert_rows_close

DATA = Path(__file__).resolve().parent / "data"


def test_realistic_error_set_has_a_canonical_seeded_form():
    study = build_study({"errors": ["realistic", "realistic:7", {"set": "realistic", "seeds": [1, 2]}, "table2"]}, {})
    assert study.values("errors") == ("realistic:0", "realistic:7", "realistic:1", "realistic:2", "table2")
    world = world_of("realistic:7", load_robot("kr10-paper"))
    want = es.make_world("realistic", load_robot("kr10-paper"), seed=7)  # the world of `calsim simulate --errors realistic --seed 7`
    assert not world.is_dh_only
    for part in ("dh_errors", "base", "placements"):
        assert getattr(world, part).tobytes() == getattr(want, part).tobytes()


@pytest.mark.parametrize(
    "errors, message",
    [
        ("realistic:x", "seed must be an integer"),
        ("realistic:1:0.1", "realistic[:SEED]"),
        ({"set": "realistic", "length_mm": 0.1}, "takes a seed, no magnitudes"),
        ("realistik", "unknown error set 'realistik'"),
    ],
)
def test_bad_realistic_values_are_refused(errors, message):
    with pytest.raises(InputError, match=message.replace("[", r"\[").replace("]", r"\]")):
        build_study({"errors": [errors]}, {})


def test_a_study_of_table2_and_realistic_separates_noise_from_model_error(tmp_path, cli):
    out = tmp_path / "s"
    res = cli("study", "--errors", "table2,realistic", "--noise", 0.01, "--poses", "20,50", "--methods", "lm", "--runs", 4, "--out", out, "--quiet")
    assert res.code == 0, res.err
    cells = {(c["params"]["errors"], c["params"]["poses"]): c for c in json.loads((out / "summary.json").read_text())["cells"]}
    assert sorted(cells) == [("realistic:0", 20), ("realistic:0", 50), ("table2", 20), ("table2", 50)]
    for (errors, poses), cell in cells.items():
        assert cell["runs"] == 4 and cell["failed"] == 0
        held_out, floor, mismatch = cell["val_mean_mm"]["median"], cell["floor_mm"], cell["mismatch_mm"]["median"]
        if errors == "table2":
            assert held_out / floor < 1.3, (poses, held_out, floor)  # a DH world: lm reaches the noise floor
            assert mismatch < 1e-9  # the true DH table is the world
            assert cell["param_rms_position_mm"]["median"] > 0.0
        else:
            assert held_out / floor > 3.0, (poses, held_out, floor)  # model error, not noise
            assert mismatch > 0.05
            assert 0.8 < mismatch / held_out < 1.05  # the mismatch is most of what lm misses
            assert cell["param_rms_position_mm"]["median"] is None  # no true DH table to compare with
    for row in read_results(out):
        has_truth = row.errors == "table2"
        assert (row.param_rms_position_mm is not None, row.param_rms_length_mm is not None, row.param_rms_angle_rad is not None) == (has_truth,) * 3


def test_noise_free_lm_run_on_a_world_misses_exactly_its_mismatch():
    """With no noise the run's identification data are the mismatch fit's data (same poses): same fit."""
    study = build_study({"errors": ["realistic:2"], "noise": [0.0], "poses": [20], "methods": ["lm"]}, {"repeats": 1, "validation_poses": 60})
    row = runner.run_one(expand(study)[0])
    assert not row.failed, row.error
    assert row.val_mean_mm == row.mismatch_mm
    assert row.mismatch_mm > 0.05


@pytest.fixture
def dh_expressible_world(monkeypatch):
    """'realistic:0' replaced by its own DH errors moved into the placements: not DH-only, yet a DH table holds it."""
    robot = load_robot("kr10-paper")
    world = World.from_error_table(robot, es.make_world("realistic", robot, seed=0).dh_errors).placements_only()
    assert not world.is_dh_only
    caches = (runner._world, runner._held_out, runner._best_dh_fit_mismatch)
    for cache in caches:
        cache.cache_clear()
    monkeypatch.setattr(runner, "_world", lambda robot_name, tool, errors: world)
    yield world
    for cache in caches:
        cache.cache_clear()


def test_mismatch_of_a_world_a_dh_table_can_express_is_zero(dh_expressible_world):
    """Zero up to LM's second-order bias: it fixes the parameters that are not identifiable at zero
    errors at 0, which costs ~(angle error)^2 x length (2.4e-7 mm at realistic sizes, 1e-3 mm at table2's)."""
    study = build_study({"errors": ["realistic:0"], "noise": [0.01], "poses": [20], "methods": ["lm"]}, {"repeats": 1, "validation_poses": 60})
    row = runner.run_one(expand(study)[0])
    assert not row.failed, row.error
    assert row.mismatch_mm < 1e-5  # the best DH fit is the world's own DH table
    assert row.val_mean_mm > 1e-3  # the run itself still sees the noise
    assert row.param_rms_position_mm is None


def test_dh_worlds_resume_with_the_rows_of_the_version_before_worlds(tmp_path, cli):
    """tests/data/study-dh-worlds was written at commit 3d113d5 (before studies measured Worlds):
    `calsim study --errors zero,random:3,random:1:0.1:0.001 --compliance off,kr10 --noise 0.01
    --poses 10 --methods lm --runs 1 --validation-poses 100`; its kr10 rows have a non-zero mismatch."""
    old = DATA / "study-dh-worlds"
    folder = tmp_path / "old"
    shutil.copytree(old, folder)
    lines = (folder / "results.csv").read_text().splitlines(keepends=True)
    assert len(lines) == 7
    (folder / "results.csv").write_text(lines[0])  # every run is done again
    res = cli("study", "--out", folder, "--quiet")
    assert res.code == 0, res.err
    want = {r.run_id: r.timeless() for r in read_results(old)}
    got = {r.run_id: r.timeless() for r in read_results(folder)}
    assert_rows_close(got, want)  # the old rows, up to another platform's rounding (tests/cross_env.py)
    again = tmp_path / "again"  # within this environment: bit-identical when run twice
    shutil.copytree(old, again)
    (again / "results.csv").write_text(lines[0])
    assert cli("study", "--out", again, "--quiet").code == 0
    assert {r.run_id: r.timeless() for r in read_results(again)} == got
    assert any(r.mismatch_mm > 0.01 for r in want.values()) and any(r.mismatch_mm < 1e-9 for r in want.values())
    assert np.all([r.param_rms_position_mm > 0 for r in want.values()])
