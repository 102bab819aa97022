"""The bad-input audit (issue 11): every command refuses what it cannot do, cleanly.

README "Guarantees" lists what is promised. Here and in test_faults.py each has tests:

* one line ``calsim: error: ...``, exit 2, no traceback: ``test_bad_input_is_refused_cleanly``
  over the table ``CASES``, one row per defect of the audit (the comment above each group
  names the issue's item), and the full-disk and read-only tests of test_faults.py;
* nothing written, input never modified: the same test compares the whole working folder
  (inputs, sidecars, symlinks, hard links, hidden files) before and after, and
  ``test_inputs_are_never_modified_by_a_successful_command`` checks the success path;
* whole files, concurrent writers refused, killed writers' litter removed: test_faults.py;
* corrupted study lines redone: test_faults.py and test_study.py's fault harness
  (``CALSIM_STUDY_FAULT``).

The shared pieces (the working folder, snapshots, tmpfs mounts) are in audit_support.py.
"""

from __future__ import annotations

import json
import os
import stat
import time
from pathlib import Path

import numpy as np
import pytest

from audit_support import DATA, LM, assert_clean_refusal, snapshot, work, write_csv  # noqa: F401  (work: a fixture)
from calsim.models.dataset import Dataset, MAX_ROWS, read_dataset, read_number_table, write_dataset
from calsim.files.exceptions import InputError


# ---------------------------------------------------------------- the table

CASES = [
    # 1. an output that is an input (or an input's sidecar), by any spelling
    (["calibrate", "m.csv", "--out", "m.csv", *LM], "is the input DATA"),
    (["calibrate", "m.csv", "--out", "m.json", *LM], "is the input DATA's sidecar"),
    (["calibrate", "m.csv", "--out", "r.json", "--rrd", "m.csv", *LM], "is the input DATA"),
    (["calibrate", "m.csv", "--validate", "v.csv", "--out", "v.csv", *LM], "is the input --validate"),
    (["calibrate", "m.csv", "--validate", "v.csv", "--out", "v.json", *LM], "is the input --validate's sidecar"),
    (["calibrate", "m.csv", "--out", "sub/../m.csv", *LM], "is the input DATA"),
    (["calibrate", "m.csv", "--out", "link.csv", *LM], "is the input DATA"),
    (["calibrate", "m.csv", "--out", "hard.csv", *LM], "is the input DATA"),
    (["calibrate", "m.csv", "--robot", "arm.toml", "--out", "arm.toml", *LM], "is the input --robot"),
    (["export-mjcf", "--robot", "arm.toml", "--out", "arm.toml"], "is the input --robot"),
    (["poses", "--select", "10", "--pool", "m.csv", "--out", "m.csv"], "is the input --pool"),
    (["poses", "--select", "10", "--pool", "p.csv", "--out", "q.csv", "--measure", "p.csv"], "is the input --pool"),
    (["compare", "--data", "m.csv", "--rrd", "m.csv", "--runs", "1", "--methods", "lm"], "is the input --data"),
    (["compare", "--data", "m.csv", "--rrd", "v.json", "--validate", "v.csv", "--runs", "1", "--methods", "lm"], "is the input --validate's sidecar"),
    (["simulate", "--poses-from", "p.csv", "--out", "p.csv"], "is the input --poses-from"),
    (["simulate", "--robot", "arm.toml", "--out", "arm.toml"], "is the input --robot"),
    (["poses-evaluate", "--robot", "arm.toml", "--out", "arm.toml", "--seeds", "1"], "is the input --robot"),
    # 3. the target is not a regular file
    (["simulate", "--out", "/dev/full"], "not a regular file"),
    (["calibrate", "m.csv", "--out", "/dev/full", *LM], "not a regular file"),
    (["calibrate", "m.csv", "--out", "r.json", "--rrd", "/dev/null", *LM], "not a regular file"),
    (["export-mjcf", "--out", "/dev/full"], "not a regular file"),
    (["poses", "--out", "/dev/full"], "not a regular file"),
    (["calibrate", "m.csv", "--out", "sub", *LM], "is a directory"),
    # 4. two outputs on one path
    (["simulate", "--out", "x.json"], "are the same file"),
    (["calibrate", "m.csv", "--out", "r.json", "--rrd", "r.json", *LM], "are the same file"),
    (["poses", "--out", "a.csv", "--measure", "a.json"], "are the same file"),
    # 5. NaN-producing numbers: every numeric option has a finite range
    (["simulate", "--noise-mm", "1e308", "--out", "n.csv"], "--noise-mm must be at most"),
    (["simulate", "--noise-mm", "nan", "--out", "n.csv"], "--noise-mm must be a finite number"),
    (["simulate", "--noise-mm", "inf", "--out", "n.csv"], "--noise-mm must be a finite number"),
    (["simulate", "--errors", "random", "--error-length-mm", "1e308", "--out", "n.csv"], "--error-length-mm must be at most"),
    (["run", "--noise-mm", "1e308", "--out", "r"], "--noise-mm must be at most"),
    (["poses", "--measure", "mm.csv", "--noise-mm", "1e308", "--out", "q.csv"], "--noise-mm must be at most"),
    (["simulate", "--tracker-pos", "1e308,0,0", "--out", "n.csv"], "--tracker-pos must lie within"),
    (["calibrate", "m.csv", "--tool-offset", "0,0,1e300", "--out", "r.json", *LM], "--tool-offset must lie within"),
    (["study", "--noise", "1e308", "--out", "st"], "noise"),
    # 7. data that cannot identify what the robot allows; non-finite magnitudes
    (["calibrate", "same.csv", "--robot", "kr10-paper", "--out", "r.json", *LM], "only 1 distinct pose(s); add at least"),
    (["calibrate", "far.csv", "--out", "r.json", *LM], "beyond 1e+06 mm"),
    # 8. unknown robot-file keys
    (["simulate", "--robot", "typo-tool.toml", "--out", "s.csv"], "unknown key(s) in [tool]: offst_mm"),
    (["simulate", "--robot", "typo-top.toml", "--out", "s.csv"], "unknown key(s) tool_offset_mm"),
    (["export-mjcf", "--robot", "typo-tool.toml", "--out", "a.xml"], "unknown key(s) in [tool]: offst_mm"),
    # 9. --robot disagreeing with the sidecar's robot
    (["calibrate", "m.csv", "--robot", "kr10r1420", "--out", "r.json", *LM], "disagrees with the robot 'kr10-paper'"),
    (["compare", "--data", "m.csv", "--robot", "kr10r1420", "--runs", "1", "--methods", "lm"], "disagrees with the robot"),
    # 11. requests that cannot fit: refused with the limit and why
    (["simulate", "--poses", "1000000000", "--out", "s.csv"], "--poses must be at most 100000"),
    (["run", "--poses", "1000000000", "--out", "r"], "--poses must be at most 100000"),
    (["run", "--validation-poses", "1000000000", "--out", "r"], "--validation-poses must be at most 100000"),
    (["identifiability", "--poses", "1000000000"], "--poses must be at most 100000"),
    (["study", "--poses", "1000000000", "--out", "st"], "pose count must be an integer from 1 to 100000"),
    (["study", "--runs", "1000000000", "--out", "st"], "more than 100000"),
    (["study", "--validation-poses", "1000000000", "--out", "st"], "'validation_poses' must be at most 100000"),
    (["poses", "--from", "1000000000", "--out", "q.csv"], "--from must be at most 100000"),
    (["poses", "--select", "1000000000", "--out", "q.csv"], "--select must be at most 100000"),
    (["uncertainty-evaluate", "--reps", "1000000000", "--out", "u.json"], "--reps must be at most"),
    (["poses-evaluate", "--seeds", "1000000000", "--out", "u.json"], "--seeds must be at most"),
    (["compare", "--runs", "1000000000"], "--runs must be at most"),
    # 14. one seed rule everywhere: integers from 0 to 2**63 - 1
    (["simulate", "--seed", "-1", "--out", "s.csv"], "--seed must be at least 0"),
    (["simulate", "--seed", str(2**63), "--out", "s.csv"], "--seed must be at most"),
    (["simulate", "--errors", "random", "--error-seed", "-1", "--out", "s.csv"], "--error-seed must be at least 0"),
    (["calibrate", "m.csv", "--seed", "-1", "--out", "r.json", *LM], "--seed must be at least 0"),
    (["run", "--seed", "-1", "--out", "r"], "--seed must be at least 0"),
    (["poses", "--seed", "-1", "--out", "q.csv"], "--seed must be at least 0"),
    (["identifiability", "--seed", "-1"], "--seed must be at least 0"),
    (["compare", "--seed", "-1"], "--seed must be at least 0"),
    (["study", "--seed", "-1", "--out", "st"], "'seed' must be an integer from 0 to 2**63 - 1"),
    (["study", "--errors", "random:-1", "--out", "st"], "seed must be an integer from 0 to 2**63 - 1"),
    # 15. targets in /proc and other folders that take no files (read-only ones: test_read_only_*)
    (["simulate", "--out", "/proc/x"], "does not accept new files"),
    (["export-mjcf", "--out", "/proc/x"], "does not accept new files"),
    (["calibrate", "m.csv", "--out", "/proc/x", *LM], "does not accept new files"),
    (["calibrate", "m.csv", "--out", "r.json", "--rrd", "/proc/x.rrd", *LM], "does not accept new files"),
    (["run", "--out", "/proc/x"], "does not accept new files"),
    (["poses", "--out", "/proc/x"], "does not accept new files"),
    (["compare", "--out", "/proc/x"], "does not accept new files"),
    (["compare", "--rrd", "/proc/x.rrd"], "does not accept new files"),
    (["poses-evaluate", "--out", "/proc/x"], "does not accept new files"),
    (["frames-evaluate", "--out", "/proc/x"], "does not accept new files"),
    (["uncertainty-evaluate", "--out", "/proc/x"], "does not accept new files"),
    (["study", "--noise", "0", "--poses", "10", "--methods", "lm", "--runs", "1", "--workers", "1", "--out", "/proc/x"], "does not accept new files"),
    (["bench", "--out", "/proc/x"], "does not accept new files"),
    # 16. tracebacks: binary robot file, overflowing bounds, bad Dask timeouts
    (["simulate", "--robot", "binary.toml", "--out", "s.csv"], "not UTF-8 text"),
    (["calibrate", "m.csv", "--robot", "binary.toml", "--out", "r.json", *LM], "not UTF-8 text"),
    (["calibrate", "m.csv", "--method", "pso", "--bound-mm", "1e308", "--out", "r.json", "--quiet"], "--bound-mm must be at most"),
    (["calibrate", "m.csv", "--method", "pso", "--bound-rad", "nan", "--out", "r.json", "--quiet"], "--bound-rad must be a finite number"),
    (["study", "--dask", "local", "--dask-timeout-s", "nan", "--out", "st"], "--dask-timeout-s must be a finite number"),
    (["study", "--dask", "local", "--dask-timeout-s", "-1", "--out", "st"], "--dask-timeout-s must be above 0"),
    (["study", "--workers", "0", "--out", "st"], "--workers must be at least 1"),
    # 17. a file that is no recording is refused before any viewer starts
    (["view", "m.csv"], "is not a Rerun recording"),
    # 18. magnitudes in the robot file
    (["simulate", "--robot", "huge.toml", "--out", "s.csv"], "'a_mm' = 1e+300 is beyond"),
    # 19. the options and outputs of the models / exports / outliers / targets / units work
    (["calibrate", "m.csv", "--out", "r.json", "--export-urdf", "arm.toml", "--robot", "arm.toml", *LM], "is the input --robot"),
    (["calibrate", "m.csv", "--out", "r.json", "--export-mjcf", "m.csv", *LM], "is the input DATA"),
    (["calibrate", "m.csv", "--out", "r.json", "--export-mjcf", "r.json", *LM], "are the same file"),
    (["calibrate", "m.csv", "--out", "r.json", "--export-urdf", "r-calibrated.toml", *LM], "are the same file"),
    (["calibrate", "m.csv", "--out", "r.json", "--export-mjcf", "/dev/full", *LM], "not a regular file"),
    (["calibrate", "m.csv", "--out", "r.json", "--export-urdf", "/proc/x.urdf", *LM], "does not accept new files"),
    (["calibrate", "m.csv", "--robot", "calibrated.toml", "--out", "result.json", *LM], "is the input --robot"),
    (["calibrate", "m.csv", "--out", "r.json", "--model", "dh+compliance", "--payload-kg", "1e308", *LM], "--payload-kg must be at most"),
    (["calibrate", "m.csv", "--out", "r.json", "--model", "dh+compliance", "--payload-kg", "nan", *LM], "--payload-kg must be a finite number"),
    (["calibrate", "m.csv", "--out", "r.json", "--model", "dh+compliance", "--mass-scale", "inf", *LM], "--mass-scale must be a finite number"),
    (["calibrate", "m.csv", "--out", "r.json", "--units", "km", *LM], "unknown length unit 'km'"),
    (["identifiability", "--model", "dh+compliance", "--payload-kg", "-1"], "--payload-kg must be at least 0"),
    (["simulate", "--outliers", "0.1:1e300", "--out", "s.csv"], "--outliers size must be at most 1000 mm"),
    (["simulate", "--targets", "0,0,0;0,0,1e300", "--out", "s.csv"], "each --targets entry must lie within"),
    (["simulate", "--errors", "realistic", "--error-seed", "-1", "--out", "s.csv"], "--error-seed must be at least 0"),
    (["run", "--out", "r", "--export-mjcf", "r/result.json"], "are the same file"),
    (["run", "--out", "r", "--export-urdf", "arm.toml", "--robot", "arm.toml"], "is the input --robot"),
    (["run", "--out", "r", "--outliers", "0.1:2-1e300"], "--outliers size must be at most 1000 mm"),
    (["export-mjcf", "--from", "m.json", "--out", "m.json"], "is the input --from"),
    (["study", "--errors", "realistic:-1", "--out", "st"], "seed must be an integer from 0 to 2**63 - 1"),
    (["study", "--tool-offsets", "0,0,1e300", "--out", "st"], "tool offset must lie within 100000 mm"),
    (["study", "--tool-offsets", "0,0,0;0,0,1e300", "--out", "st"], "tool offset must lie within 100000 mm"),
    (["run", "--out", "r", "--targets", "0,0,0;0,0,1e300"], "each --targets entry must lie within"),
    (["run", "--out", "r", "--model", "nope"], "unknown model 'nope'"),
    (["run", "--out", "r", "--model", "joint-frames+compliance", "--export-urdf", "a.urdf"], "URDF cannot express the joint compliance"),
    (["compensate", "m.csv", "--calibration", "nope.json", "--out", "c.csv"], "no such result file"),
    (["run", "--out", "r", "--model", "dh+compliance", "--payload-kg", "nan"], "--payload-kg must be a finite number"),
    (["run", "--out", "r", "--model", "dh+compliance", "--compliance-joints", "2,x"], "--compliance-joints must be comma-separated"),
]

# issue 17: a held-out set of another arm (defect 8), unbounded budgets (defect 10)
CASES += [
    (["calibrate", "m.csv", "--validate", "k.csv", "--out", "r.json", *LM], "its sidecar names robot 'kr10r1420', another arm"),
    (["calibrate", "m.csv", "--validate", "w.csv", "--out", "r.json", *LM], "was simulated on another arm than m.csv"),
    (["compare", "--data", "m.csv", "--validate", "k.csv", "--runs", "1", "--methods", "lm", "--quiet"], "its sidecar names robot 'kr10r1420'"),
    (["compare", "--data", "m.csv", "--validate", "w.csv", "--runs", "1", "--methods", "lm", "--quiet"], "was simulated on another arm"),
    (["calibrate", "m.csv", "--method", "pso", "--budget", "1000000000", "--out", "r.json", "--quiet"], "--budget must be at most 1e+08"),
    (["run", "--budget", "100000001", "--out", "r"], "--budget must be at most 1e+08"),
    (["compare", "--budget", "1000000000", "--runs", "1", "--methods", "pso"], "--budget must be at most 1e+08"),
    (["study", "--budget", "1000000000", "--out", "st"], "'budget' must be at most 1e+08"),
    # issue 17: simulate's joint effects (compliance, payload, encoder, backlash)
    (["simulate", "--payload-kg", "5", "--out", "s.csv"], "--payload-kg loads a compliant arm: give --compliance too"),
    (["simulate", "--compliance", "stiff", "--out", "s.csv"], "unknown --compliance 'stiff'"),
    (["simulate", "--compliance", "kr10", "--payload-kg", "1e308", "--out", "s.csv"], "--payload-kg must be at most"),
    (["simulate", "--backlash-deg", "nan", "--out", "s.csv"], "--backlash-deg must be a finite number"),
    (["simulate", "--encoder-step-deg", "20", "--out", "s.csv"], "--encoder-step-deg must be at most 10"),
]


@pytest.mark.parametrize("argv, expected", CASES, ids=[" ".join(a)[:70] for a, _ in CASES])
def test_bad_input_is_refused_cleanly(cli, work, monkeypatch, argv, expected):
    """One line, exit 2, no traceback; the folder (inputs included) is exactly as before."""
    from calsim.cli import view_cmd

    monkeypatch.setattr(view_cmd.subprocess, "call", lambda *a, **k: pytest.fail("the viewer was started"))
    before = snapshot(work)
    res = cli(*argv)
    assert_clean_refusal(res, expected)
    assert snapshot(work) == before
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)  # a device target is never replaced


# ---------------------------------------------------------------- guarantees on the success path


def test_inputs_are_never_modified_by_a_successful_command(cli, work):
    before = {name: (work / name).read_bytes() for name in ("m.csv", "m.json", "v.csv", "v.json", "arm.toml")}
    res = cli("calibrate", "m.csv", "--validate", "v.csv", "--robot", "arm.toml", "--out", "r.json", "--method", "lm", "--quiet")
    assert res.code == 0, res.err
    assert {name: (work / name).read_bytes() for name in before} == before
    assert json.loads((work / "r.json").read_text())["method"] == "lm"


def test_a_symlinked_output_is_written_through_and_stays_a_link(cli, work):
    (work / "real.json").write_text("old\n")
    (work / "out.json").symlink_to("real.json")
    assert cli("calibrate", "m.csv", "--out", "out.json", "--method", "lm", "--quiet").code == 0
    assert (work / "out.json").is_symlink() and os.readlink(work / "out.json") == "real.json"
    assert json.loads((work / "real.json").read_text())["method"] == "lm"


def test_calibrate_uses_the_robot_named_in_the_sidecar(cli, work):
    assert cli("simulate", "--robot", "kr10r1420", "--poses", "30", "--noise-mm", "0.01", "--out", "k.csv").code == 0
    res = cli("calibrate", "k.csv", "--out", "r.json", "--method", "lm", "--quiet")
    assert res.code == 0, res.err
    assert json.loads((work / "r.json").read_text())["robot"] == "kr10r1420"
    # the matching robot given explicitly agrees (same joint tables)
    assert cli("calibrate", "k.csv", "--robot", "kr10r1420", "--out", "r2.json", "--method", "lm", "--quiet").code == 0


def test_the_robot_file_named_by_a_sidecar_is_an_input_too(cli, work):
    assert cli("simulate", "--robot", "arm.toml", "--poses", "20", "--out", "a.csv").code == 0
    before = snapshot(work)
    assert_clean_refusal(cli("calibrate", "a.csv", "--out", "arm.toml", *LM), "is the input robot file arm.toml")
    assert snapshot(work) == before


def test_write_dataset_never_writes_nan(tmp_path):
    bad = Dataset(np.zeros((3, 6)), np.array([[1.0, 2.0, 3.0], [np.nan, 0.0, 0.0], [1.0, 1.0, np.inf]]))
    with pytest.raises(InputError, match="NaN or infinite"):
        write_dataset(tmp_path / "m.csv", bad)
    assert list(tmp_path.iterdir()) == []


def test_robot_top_level_and_tool_keys_are_checked(work):
    from calsim.models.robot import load_robot

    with pytest.raises(InputError, match=r"unknown key\(s\) in \[tool\]: offst_mm"):
        load_robot(str(work / "typo-tool.toml"))
    with pytest.raises(InputError, match=r"unknown key\(s\) tool_offset_mm"):
        load_robot(str(work / "typo-top.toml"))
    assert load_robot(str(work / "arm.toml")).tool_offset_mm == load_robot("kr10-paper").tool_offset_mm


def test_calibration_library_refuses_identical_poses():
    """The library call, not just the command, refuses data that cannot reach the structural rank."""
    from calsim.models.robot import load_robot
    from calsim.optim.calibration import calibrate

    data = read_dataset(DATA / "table2-n20.csv")
    few = Dataset(np.concatenate([data.q_deg[:3]] * 7), np.concatenate([data.points_mm[:3]] * 7))  # 21 poses, 3 distinct
    with pytest.raises(InputError, match=r"only 3 distinct pose\(s\); add at least 4 more distinct"):
        calibrate(load_robot("kr10-paper"), few, method="lm")


# ---------------------------------------------------------------- large files (item 13)


def test_a_csv_beyond_the_row_limit_is_refused_while_reading(cli, work):
    data = read_dataset(work / "m.csv")
    reps = MAX_ROWS // data.n + 1
    write_csv(work / "big.csv", np.tile(data.q_deg, (reps, 1)), np.tile(data.points_mm, (reps, 1)))
    start = time.perf_counter()
    res = cli("calibrate", "big.csv", "--out", "r.json", "--method", "lm", "--quiet")
    assert_clean_refusal(res, f"more than {MAX_ROWS} data rows")
    assert not (work / "r.json").exists()
    assert time.perf_counter() - start < 120  # a guard: the refusal comes while reading, not after identifying


def test_row_limit_is_exact(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("a,b\n" + "1,2\n" * 5)
    assert read_number_table(path, max_rows=5)[1].shape == (5, 2)
    with pytest.raises(InputError, match="more than 4 data rows"):
        read_number_table(path, max_rows=4)


def test_undecodable_csv_is_one_clean_line(cli, work):
    (work / "bad.csv").write_bytes((work / "m.csv").read_bytes()[:200] + b"\xff\xfe\x80" + b"\n")
    assert_clean_refusal(cli("calibrate", "bad.csv", "--out", "r.json", "--quiet"), "cannot read")




# ---------------------------------------------------------------- named columns and --fix / --free (issue 18)


def _column_files(folder) -> None:
    """Bad measurement files for COLUMN_CASES, made from m.csv (20 poses of kr10-paper, no sidecar)."""
    data = read_dataset(folder / "m.csv")
    q, p = data.q_deg, data.points_mm

    def table(names, columns):
        rows = [",".join(c[r] if isinstance(c[r], str) else repr(float(c[r])) for c in columns) for r in range(len(q))]
        return "\n".join([",".join(names), *rows]) + "\n"

    own = [f"q{i}_deg" for i in range(1, 7)]
    files = {
        "j.csv": table(["j1", "j2", "j3", "j4", "j5", "j6", "x", "y", "z"], [*q.T, *p.T]),
        "dup.csv": table([*own, "x_mm", "y_mm", "z_mm", "X_MM"], [*q.T, *p.T, p[:, 0]]),
        "text.csv": table([*own, "x_mm", "y_mm", "z_mm"], [*q[:, :2].T, np.array(["n/a"] * len(q), dtype=object), *q[:, 3:].T, *p.T]),
        "sig.csv": table([*own, "x_mm", "y_mm", "z_mm", "s_mm"], [*q.T, *p.T, np.zeros(len(q))]),
        "metres.csv": table([*own, "x_mm", "y_mm", "z_mm"], [*q.T, *(p / 1000).T]),
        "two.csv": table([*own, "x1_mm", "y1_mm", "z1_mm", "x2_mm", "y2_mm", "z2_mm"], [*q.T, *p.T, *p.T]),
    }
    for name, text in files.items():
        (folder / name).write_text(text)


J = ["--joint-columns", "j1,j2,j3,j4,j5,j6"]
COLUMN_CASES = [
    (["calibrate", "j.csv", "--out", "r.json", *LM], "no joint columns q1_deg..q6_deg"),
    (["calibrate", "j.csv", "--out", "r.json", *LM], "name the joint columns with --joint-columns"),
    (["calibrate", "j.csv", "--out", "r.json", *J, *LM], "no point columns x_mm,y_mm,z_mm"),
    (["calibrate", "j.csv", "--out", "r.json", *J, "--point-columns", "x,y,w", *LM], "missing w (a point column); the file's columns are j1,j2,j3,j4,j5,j6,x,y,z"),
    (["calibrate", "j.csv", "--out", "r.json", "--joint-columns", "j1,j2,j3,j4,j5,j7", "--point-columns", "x,y,z", *LM], "missing j7 (a joint column)"),
    (["calibrate", "j.csv", "--out", "r.json", "--joint-columns", "j1,j2,j3,j4,j5", "--point-columns", "x,y,z", *LM], "names 5 columns, the robot has 6 joints"),
    (["calibrate", "j.csv", "--out", "r.json", "--joint-columns", "j1,j2,j3,j4,j5,j1", "--point-columns", "x,y,z", *LM], "column j1 is named twice"),
    (["calibrate", "j.csv", "--out", "r.json", *J, "--point-columns", "x,y", *LM], "--point-columns must be 'x,y,z' column names"),
    (["calibrate", "j.csv", "--out", "r.json", "--joint-columns", "j1,,j3", *LM], "--joint-columns must be comma-separated column names"),
    (["calibrate", "dup.csv", "--out", "r.json", *LM], "column x_mm appears 2 times in the header"),
    (["calibrate", "text.csv", "--out", "r.json", *LM], "column q3_deg: not a number ('n/a')"),
    (["calibrate", "sig.csv", "--out", "r.json", "--sigma-column", "s_mm", *LM], "must hold positive sigmas"),
    (["calibrate", "sig.csv", "--out", "r.json", "--sigma-column", "noise", *LM], "missing noise (a --sigma-column column)"),
    (["calibrate", "metres.csv", "--out", "r.json", *LM], "they look like metres"),
    (["calibrate", "m.csv", "--out", "r.json", "--units", "m", *LM], "look 1000x too large"),
    (["calibrate", "m.csv", "--out", "r.json", "--angle-units", "grad", *LM], "unknown angle unit 'grad'"),
    (["calibrate", "two.csv", "--out", "r.json", *LM], "give the targets' offsets with --targets"),
    (["calibrate", "two.csv", "--out", "r.json", "--targets", "0,0,0;0,0,1;0,0,2", *LM], "--targets gives 3 offsets"),
    (["calibrate", "m.csv", "--out", "r.json", "--targets", "0,0,0;0,0,1", "--tool-offset", "0,0,1", *LM], "not both"),
    (["compare", "--data", "j.csv", "--runs", "1", "--methods", "lm"], "no joint columns q1_deg..q6_deg"),
    (["identifiability", "--from", "j.csv", *J], "no point columns"),
    (["calibrate", "m.csv", "--out", "r.json", "--fix", "dalpha*,nope*", *LM], "--fix pattern 'nope*' matches no parameter of the model; its parameters are da1, dalpha1"),
    (["calibrate", "m.csv", "--out", "r.json", "--free", "zz", *LM], "--free pattern 'zz' matches no parameter"),
    (["calibrate", "m.csv", "--out", "r.json", "--fix", "*", *LM], "nothing to identify"),
    (["calibrate", "m.csv", "--out", "r.json", "--model", "offsets", "--fix", "*", *LM], "add --estimate base,tool for a registration only"),
    (["calibrate", "m.csv", "--out", "r.json", "--fix", ",", *LM], "--fix must be comma-separated glob patterns"),
    (["run", "--out", "r", "--fix", "*"], "nothing to identify"),
    (["run", "--out", "r", "--model", "offsets", "--free", "dd*"], "--free pattern 'dd*' matches no parameter"),
    (["identifiability", "--fix", "base*"], "--fix pattern 'base*' matches no parameter"),
    (["identifiability", "--model", "joint-frames", "--fix", "*"], "nothing to identify"),
]


@pytest.mark.parametrize("argv, expected", COLUMN_CASES, ids=[" ".join(a)[:70] for a, _ in COLUMN_CASES])
def test_bad_columns_and_parameter_choices_are_refused_cleanly(cli, work, argv, expected):
    """Named-column files and --fix / --free: one line, exit 2, nothing written, inputs untouched."""
    _column_files(work)
    before = snapshot(work)
    assert_clean_refusal(cli(*argv), expected)
    assert snapshot(work) == before


# ---------------------------------------------------------------- issue 17: the second audit (classes 3, 4, 7, 11, 12, 14)


def _deep(levels: int) -> str:
    return "[" * levels + "]" * levels


@pytest.fixture
def odd(work) -> Path:
    """Documents that once gave tracebacks: deep nesting, huge integers, numbers out of range, wrong types."""
    side = json.loads((work / "m.json").read_text())
    texts = {
        "deep.json": '{"noise": ' + _deep(100_000) + "}",
        "digits.json": '{"seed": 1' + "0" * 5000 + "}",
        "int400.json": json.dumps({**side, "tool_offset_mm": [10**400, 0, 0]}),
        "far-tool.json": json.dumps({**side, "tool_offset_mm": [1e308, 0.0, 0.0]}),
        "effects.json": json.dumps({**side, "joint_effects": []}),
        "deep.toml": (work / "arm.toml").read_text().replace("a_mm = 150.0", "a_mm = " + _deep(100_000), 1),
        "digits.toml": (work / "arm.toml").read_text().replace("a_mm = 150.0", "a_mm = 1" + "0" * 5000, 1),
        "int400.toml": (work / "arm.toml").read_text().replace("a_mm = 150.0", "a_mm = 1" + "0" * 400, 1),
        "long-header.csv": "q1_deg," * 20_000 + "x_mm\n0\n",
    }
    for name, text in texts.items():
        (work / name).write_text(text)
    for stem in ("deep", "digits", "int400", "far-tool", "effects"):
        (work / f"{stem}.csv").write_bytes((work / "m.csv").read_bytes())  # the sidecar is the odd part
    return work


def _result_doc(work, **changes) -> str:
    """A result.json of the working folder's data, with ``changes`` (None: the key removed)."""
    doc = json.loads((work / "result.json").read_text())
    for key, value in changes.items():
        if value is None:
            doc.pop(key, None)
        else:
            doc[key] = value
    return json.dumps(doc)


ODD_CASES = [
    # 4. deep nesting, integers beyond the conversion limit and beyond float range: sidecars, robot files
    (["calibrate", "deep.csv", "--out", "r.json", *LM], "deep.json: not valid JSON (nested too deeply)"),
    (["calibrate", "digits.csv", "--out", "r.json", *LM], "digits.json: not valid JSON (integer of 5001 digits is out of range)"),
    (["calibrate", "int400.csv", "--out", "r.json", *LM], "int400.json: not valid JSON (integer of 401 digits is out of range)"),
    (["simulate", "--robot", "deep.toml", "--out", "s.csv"], "deep.toml: not valid TOML (nested too deeply)"),
    (["simulate", "--robot", "digits.toml", "--out", "s.csv"], "digits.toml: not valid TOML"),
    (["simulate", "--robot", "int400.toml", "--out", "s.csv"], "int400.toml: an integer of 1329 bits is out of range"),
    (["export-mjcf", "--robot", "deep.toml", "--out", "a.xml"], "not valid TOML (nested too deeply)"),
    # 11. numbers in sidecars range-checked; structure errors are one line
    (["calibrate", "far-tool.csv", "--out", "r.json", *LM], "far-tool.json: tool_offset_mm must be three numbers within 100000 mm"),
    (["calibrate", "effects.csv", "--out", "r.json", *LM], "effects.json: joint_effects must be an object"),
    # 3. a line longer than any calsim CSV line (a one-line 200 MB header took 1.7 GB)
    (["calibrate", "long-header.csv", "--out", "r.json", *LM], "long-header.csv: line 1 is longer than 65536 characters"),
    (["poses", "--select", "10", "--pool", "long-header.csv", "--out", "q.csv"], "line 1 is longer than 65536 characters"),
    # 12. output names: empty, longer than a file name can be (also a derived name: <stem>-calibrated.toml)
    (["calibrate", "m.csv", "--out", "", *LM], "names no file"),
    (["simulate", "--out", ""], "names no file"),
    (["export-mjcf", "--out", ""], "names no file"),
    (["calibrate", "m.csv", "--rrd", "", "--out", "r.json", *LM], "--rrd '.' names no file"),
    (["calibrate", "m.csv", "--out", "a" * 260 + ".json", *LM], "is 265 bytes; file names are at most 255 bytes"),
    (["calibrate", "m.csv", "--out", "a" * 240, *LM], "is 256 bytes; file names are at most 255 bytes"),
    (["simulate", "--out", "s" * 252 + ".csv"], "is 256 bytes; file names are at most 255 bytes"),
    (["run", "--out", "r" * 300, *LM], "file names are at most 255 bytes"),
    (["calibrate", "m.csv", "--out", "d" * 300 + "/r.json", *LM], "file names are at most 255 bytes"),
    (["study", "--noise", "0", "--poses", "10", "--methods", "lm", "--runs", "1", "--out", "s" * 300], "file names are at most 255 bytes"),
    (["compare", "--runs", "1", "--methods", "lm", "--out", "c" * 300], "file names are at most 255 bytes"),
]


@pytest.mark.parametrize("argv, expected", ODD_CASES, ids=[" ".join(a)[:70] for a, _ in ODD_CASES])
def test_malformed_documents_and_names_are_refused_cleanly(cli, odd, argv, expected):
    before = snapshot(odd)
    assert_clean_refusal(cli(*argv), expected)
    assert snapshot(odd) == before


@pytest.fixture
def result_json(cli, work) -> Path:
    assert cli("calibrate", "m.csv", "--out", "result.json", *LM).code == 0
    return work / "result.json"


FROM_CASES = [  # 11 and 4: export-mjcf --from a hand-edited result.json
    ({"error_table": [[1e299, 0, 0, 0]] + [[0, 0, 0, 0]] * 5}, "error_table must be rows of 4 numbers within 100000"),
    ({"error_table": "x"}, "error_table must be rows of 4 numbers"),
    ({"frames": []}, "frames and frames.tool must be objects"),
    ({"frames": {"tool": {"offset_mm": [1e308, 0, 0]}}}, "frames.tool.offset_mm must be three numbers"),
    ({"tool_offset_mm": [1e308, 0, 0]}, "tool_offset_mm must be three numbers within 100000 mm"),
    ({"not_identified": [1]}, "not_identified must be a list of names"),
    ({"robot_name": 5}, "robot and robot_name must be strings"),
]


@pytest.mark.parametrize("changes, expected", FROM_CASES, ids=[next(iter(c)) + ":" + e[:30] for c, e in FROM_CASES])
def test_export_from_a_hand_edited_result_is_refused_cleanly(cli, result_json, changes, expected):
    (result_json.parent / "edited.json").write_text(_result_doc(result_json.parent, **changes))
    before = snapshot(result_json.parent)
    assert_clean_refusal(cli("export-mjcf", "--from", "edited.json", "--out", "a.xml"), expected)
    assert snapshot(result_json.parent) == before


@pytest.mark.parametrize("text", ['{"a": ' + "[" * 100_000 + "]" * 100_000 + "}", '{"a": 1' + "0" * 5000 + "}", "[" * 40 + "]" * 40])
def test_a_deep_or_huge_result_document_is_one_line(cli, work, text):
    (work / "odd.json").write_text(text)
    assert_clean_refusal(cli("export-mjcf", "--from", "odd.json", "--out", "a.xml"), "odd.json: ")


# 3. every reader checks the file's size before it reads: files one byte past their limit (sparse)
SIZE_CASES = [
    ("big.csv", "m.csv", "MAX_CSV_BYTES", ["calibrate", "big.csv", "--out", "r.json", *LM], "the dataset file is larger than 64 MB"),
    ("pool.csv", "p.csv", "MAX_CSV_BYTES", ["poses", "--select", "10", "--pool", "pool.csv", "--out", "q.csv"], "the pose file is larger than 64 MB"),
    ("val.csv", "m.csv", "MAX_CSV_BYTES", ["calibrate", "m.csv", "--validate", "val.csv", "--out", "r.json", *LM], "val.csv: the dataset file is larger"),
    ("big.toml", "arm.toml", "MAX_DOCUMENT_BYTES", ["simulate", "--robot", "big.toml", "--out", "s.csv"], "big.toml: the robot file is larger than 16 MB"),
    ("side.json", "m.json", "MAX_DOCUMENT_BYTES", ["calibrate", "side.csv", "--out", "r.json", *LM], "side.json: the sidecar is larger than 16 MB"),
    ("from.json", "m.json", "MAX_DOCUMENT_BYTES", ["export-mjcf", "--from", "from.json", "--out", "a.xml"], "from.json: the file is larger than 16 MB"),
    ("grid.toml", None, "MAX_DOCUMENT_BYTES", ["study", "--file", "grid.toml", "--out", "st"], "grid.toml: the study file is larger than 16 MB"),
]


@pytest.mark.parametrize("name, source, limit, argv, expected", SIZE_CASES, ids=[c[0] for c in SIZE_CASES])
def test_a_file_past_its_size_limit_is_refused_before_it_is_read(cli, work, name, source, limit, argv, expected):
    from calsim.files import limits

    path = work / name
    path.write_bytes((work / source).read_bytes() if source else b"[grid]\n")
    os.truncate(path, getattr(limits, limit) + 1)  # sparse: nothing is stored, and nothing may be read
    if name == "side.json":
        (work / "side.csv").write_bytes((work / "m.csv").read_bytes())
    before = snapshot(work)
    assert_clean_refusal(cli(*argv), expected)
    assert snapshot(work) == before


SLIDE_CASES = [
    (np.linspace(0.015, 0.35, 20), "look like metres; pass --units m"),  # metres read as mm
    (np.linspace(15e3, 350e3, 20), "look 1000x too large"),  # mm read as um, or a wrong unit
]


@pytest.mark.parametrize("slide, expected", SLIDE_CASES)
def test_prismatic_readings_in_the_wrong_unit_are_refused(slide, expected):
    """The metres-for-millimetres check on a prismatic joint (range 0..350 mm), against its range."""
    import dataclasses

    from calsim.models.robot import load_robot
    from calsim.optim.report import check_slide_units

    arm = load_robot("kr10-paper")
    joints = list(arm.joints)
    joints[0] = dataclasses.replace(joints[0], kind="prismatic", name="torso", min_rad=0.0, max_rad=350.0)
    arm = dataclasses.replace(arm, joints=tuple(joints))
    check_slide_units(arm, np.linspace(15.0, 350.0, 20)[:, None])  # millimetres: accepted
    with pytest.raises(InputError, match=expected):
        check_slide_units(arm, slide[:, None])


# 7. files calsim writes can be read back whatever the robot's name


@pytest.mark.parametrize("name", ["arm 😀", "arm\nsecond line", 'a<b & "c"', "tab\there", "bell\x07\x7f"], ids=["emoji", "newline", "xml", "tab", "control"])
def test_a_robot_name_of_any_text_gives_files_that_read_back(cli, work, name):
    import tomllib
    import xml.etree.ElementTree as ET

    from calsim.files.escapes import toml_string
    from calsim.models.robot import load_robot

    text = (work / "arm.toml").read_text()
    (work / "named.toml").write_text(text.replace('name = "kr10-paper"', f"name = {toml_string(name)}", 1))
    assert load_robot("named.toml").name == name  # the test's own file is valid TOML
    res = cli("calibrate", "m.csv", "--robot", "named.toml", "--out", "r.json", "--export-urdf", "r.urdf", "--export-mjcf", "r.xml", *LM)
    assert res.code == 0, res.err
    calibrated = tomllib.loads((work / "r-calibrated.toml").read_text())  # an independent parser
    assert calibrated["name"] == f"{name}-calibrated"
    assert load_robot("r-calibrated.toml").name == f"{name}-calibrated"
    held = "".join("\ufffd" if c < " " and c not in "\t\n\r" else c for c in name)  # XML 1.0 cannot hold other control characters
    assert ET.parse(work / "r.urdf").getroot().get("name") == f"{held}-calibrated"
    spaced = "".join(" " if c in "\t\n\r" else c for c in held)  # MuJoCo writes them raw: XML reads them as spaces
    assert ET.parse(work / "r.xml").getroot().get("model") == f"{spaced}-calibrated"  # named after the calibration (issue 21)


# 12. a legal name of 230-255 bytes can be written: its partial file is never longer than it


@pytest.mark.parametrize("length", [230, 244, 255])
def test_a_long_legal_output_name_is_written(cli, work, length):
    name = "s" * (length - 5) + ".csv"  # its sidecar, NAME.json, is ``length`` bytes
    res = cli("simulate", "--poses", "20", "--out", name)
    assert res.code == 0, res.err
    assert read_dataset(work / name).n == 20
    assert [p.name for p in work.iterdir() if p.name.endswith(".partial")] == []


def test_the_partial_file_of_a_long_name_is_short_and_still_names_its_writer(tmp_path):
    from calsim.files import outputs

    long = tmp_path / ("x" * 250)
    partial = outputs.partial_path(long)
    assert len(partial.name.encode()) < len(long.name)
    partial.write_text("half")
    assert outputs.partial_writers(tmp_path, long.name) == [(partial, os.getpid())]
    assert outputs.partial_writers(tmp_path, "y" * 250) == []  # another long name: not its partial file


# 14. the working folder deleted under the command


def test_a_deleted_working_folder_is_one_line(cli, tmp_path, monkeypatch):
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    for argv in (["simulate", "--out", "s.csv"], ["robots"], ["calibrate", "m.csv"]):
        assert_clean_refusal(cli(*argv), "the current folder cannot be used")


def test_a_wide_csv_is_limited_to_fewer_rows(work, monkeypatch):
    """Class 3: memory follows the numbers read (MAX_CELLS), not only the rows: 9 columns x 10 rows here."""
    from calsim.models import dataset

    monkeypatch.setattr(dataset, "MAX_CELLS", 90)
    with pytest.raises(InputError, match="more than 10 data rows"):
        read_dataset(work / "m.csv")  # 20 rows of 9 columns
    monkeypatch.setattr(dataset, "MAX_CELLS", 180)
    assert read_dataset(work / "m.csv").n == 20
