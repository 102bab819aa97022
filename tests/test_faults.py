"""Faults around the commands (issue 11): full and read-only file systems, concurrent and killed
writers, damaged study files. Each test names the guarantee of README "Guarantees" it checks.

The full-disk and read-only tests mount a small tmpfs inside the test (root only); when mounting
is impossible they fail and say so rather than skip.
"""

from __future__ import annotations

import dataclasses
from contextlib import contextmanager
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from audit_support import (  # noqa: F401  (work: a fixture)
    CHILD_TIMEOUT_S, LM, RERUN, assert_clean_refusal, assert_no_litter, full_disk, snapshot, tmpfs, work,
)
from calsim.files import outputs
from calsim.files.exceptions import InputError


FULL_DISK_CASES = [  # run on a full disk, and with 4 kB left (the disk fills up during the write)
    (["simulate", "--poses", "100", "--out", "FULL/m.csv"], "No space left on device"),
    (["export-mjcf", "--out", "FULL/a.xml"], "No space left on device"),
    (["calibrate", "m.csv", "--out", "FULL/r.json", *LM], "No space left on device"),
    (["poses", "--select", "10", "--from", "100", "--out", "FULL/q.csv"], "No space left on device"),
    (["run", "--poses", "10", "--validation-poses", "10", "--out", "FULL/run", *LM], "No space left on device"),
    (["study", "--noise", "0", "--poses", "10", "--methods", "lm", "--runs", "1", "--workers", "1", "--out", "FULL/st", "--quiet"], "No space left on device"),
]


FULL_DISK_RUNS = [(argv, expected, 0) for argv, expected in FULL_DISK_CASES] + [
    (argv, expected, 4096) for argv, expected in FULL_DISK_CASES if argv[0] != "export-mjcf"  # its XML fits in 4 kB
]


@pytest.mark.parametrize("argv, expected, leave", FULL_DISK_RUNS, ids=[f"{a[0]} {'while writing' if k else 'full before'}" for a, _, k in FULL_DISK_RUNS])
def test_a_full_disk_is_one_clean_line_and_leaves_no_partial_files(cli, work, argv, expected, leave):
    with full_disk(work / "FULL", leave) as folder:
        before = snapshot(work)
        res = cli(*[a.replace("FULL", str(folder)) for a in argv])
        assert_clean_refusal(res, expected)
        assert_no_litter(folder)
        outside = {k: v for k, v in snapshot(work).items() if not k.startswith("FULL")}
        assert outside == {k: v for k, v in before.items() if not k.startswith("FULL")}


def test_a_recording_on_a_full_disk_ends_promptly_with_a_clean_error(work):
    """Item 12: ``calibrate --rrd`` onto a full disk used to hang; run as a child with a guard timeout."""
    with full_disk(work / "FULL", 4096) as folder:
        done = subprocess.run(
            [sys.executable, "-m", "calsim.cli.main", "calibrate", "m.csv", "--out", "r.json", "--rrd", str(folder / "c.rrd"), *LM],
            capture_output=True, text=True, timeout=CHILD_TIMEOUT_S,
        )
        assert done.returncode == 2, done.stderr
        assert done.stderr.strip().splitlines() == [done.stderr.strip()] and "No space left on device" in done.stderr
        assert_no_litter(folder)
        assert not (folder / "c.rrd").exists() and not (work / "r.json").exists()


def test_a_study_whose_disk_fills_up_stops_cleanly_and_resumes(cli, work):
    """The fault harness's ``enospc-after:K``: the results file fills up after one row."""
    args = ["study", "--noise", "0", "--poses", "10,12", "--methods", "lm", "--runs", "1", "--workers", "1", "--out", "st", "--quiet"]
    env = {**os.environ, "CALSIM_STUDY_FAULT": "enospc-after:1"}
    done = subprocess.run([sys.executable, "-m", "calsim.cli.main", *args], capture_output=True, text=True, env=env, timeout=CHILD_TIMEOUT_S)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("calsim: error: cannot append to")
    assert "No space left on device" in done.stderr and "Traceback" not in done.stderr
    res = cli(*args)
    assert res.code == 0, res.err
    from calsim.optim.studies.results import read_results

    assert len(read_results(work / "st")) == 2


@pytest.mark.parametrize("in_cwd", [False, True], ids=["run --out ro/run", "run in a read-only cwd"])
def test_read_only_folders_are_refused_before_any_work(cli, work, monkeypatch, in_cwd):
    with tmpfs(work / "ro", "ro,size=64k") as folder:
        if in_cwd:
            monkeypatch.chdir(folder)
            res = cli("run", "--poses", "10", *LM)
        else:
            res = cli("run", "--out", folder / "run", "--poses", "10", *LM)
        assert_clean_refusal(res, "does not accept new files")
        assert list(folder.iterdir()) == []
        assert_clean_refusal(cli("simulate", "--out", folder / "m.csv"), "does not accept new files")


# ---------------------------------------------------------------- concurrent writers (item 2) and litter (item 19)


def _child(args, cwd) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "calsim.cli.main", *map(str, args)], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(children) -> list[tuple[int, str]]:
    return [(c.wait(timeout=CHILD_TIMEOUT_S), c.communicate()[1]) for c in children]


# Both children do the same work from the same start, so they write at about the same moment
# whatever the work costs: a small budget keeps the race and spares the default 40,000 evaluations.
CONCURRENT_BUDGET = ["--budget", "4000"]


def test_two_calibrations_into_one_file_never_corrupt_it(work):
    args = ["calibrate", "m.csv", "--method", "sa", *CONCURRENT_BUDGET, "--out", "r.json", "--rrd", "c.rrd", "--quiet"]
    results = _finish([_child(args, work), _child(args, work)])
    codes = sorted(code for code, _ in results)
    assert codes[0] == 0 and codes[1] in (0, 2), results
    for code, err in results:
        if code == 2:
            assert len(err.strip().splitlines()) == 1 and "another process while this command ran" in err, err
    json.loads((work / "r.json").read_text())
    verified = subprocess.run([str(RERUN), "rrd", "verify", str(work / "c.rrd")], capture_output=True, text=True)
    assert verified.returncode == 0, verified.stderr
    assert_no_litter(work)


def test_two_runs_into_one_folder_leave_one_complete_run(work):
    args = ["run", "--method", "sa", *CONCURRENT_BUDGET, "--poses", "20", "--validation-poses", "20", "--out", "r", "--quiet"]
    results = _finish([_child(args, work), _child(args, work)])
    assert sorted(code for code, _ in results)[0] == 0, results
    for code, err in results:
        assert code in (0, 2) and "Traceback" not in err, err
    assert sorted(p.name for p in (work / "r").iterdir()) == sorted(
        ["measurements.csv", "measurements.json", "validation.csv", "validation.json", "result.json", "calibrated.toml", "run.rrd"]
    )
    verified = subprocess.run([str(RERUN), "rrd", "verify", str(work / "r" / "run.rrd")], capture_output=True, text=True)
    assert verified.returncode == 0, verified.stderr


def test_a_target_written_by_another_process_meanwhile_is_not_replaced(tmp_path):
    target = tmp_path / "r.json"
    outputs.begin_command()
    try:
        time.sleep(0.05)
        target.write_text("the other writer's\n")
        with pytest.raises(InputError, match="written by another process while this command ran"):
            outputs.write_files({target: "ours\n"})
    finally:
        outputs.end_command()
    assert target.read_text() == "the other writer's\n" and sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def _wait_for_exec(pid: int, marker: bytes, timeout_s: float = 30.0) -> None:
    """Wait until the child's /proc command line shows ``marker``: its exec is done (a guard, nothing timed)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            if marker in fh.read():
                return
        time.sleep(0.01)
    raise AssertionError(f"process {pid} did not start its program within {timeout_s} s")


def test_a_target_being_written_by_a_live_process_is_refused_and_a_dead_ones_litter_removed(cli, work):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _wait_for_exec(sleeper.pid, b"time.sleep")  # past the moment of exec, when /proc may show no command line
        partial = work / f".r.json.{sleeper.pid}-0123abcd.partial"
        partial.write_text("half")
        assert_clean_refusal(cli("calibrate", "m.csv", "--out", "r.json", *LM), f"being written by another calsim process (pid {sleeper.pid})")
    finally:
        sleeper.kill()
        sleeper.wait()
    assert cli("calibrate", "m.csv", "--out", "r.json", *LM).code == 0  # the writer is dead: its partial is litter
    assert not partial.exists() and (work / "r.json").is_file()


def test_a_partial_file_whose_pid_was_recycled_by_another_program_is_litter(cli, work):
    other = subprocess.Popen(["sleep", "60"])  # alive, but no calsim writer
    try:
        _wait_for_exec(other.pid, b"sleep")  # until then /proc shows the forking Python's command line
        partial = work / f".r.json.{other.pid}-0123abcd.partial"
        partial.write_text("half")
        assert cli("calibrate", "m.csv", "--out", "r.json", *LM).code == 0
        assert not partial.exists()
    finally:
        other.kill()
        other.wait()


def test_a_run_folder_in_use_is_refused(cli, work):
    (work / "r").mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDONLY); fcntl.flock(fd, fcntl.LOCK_EX); print('locked', flush=True); time.sleep(60)", str(work / "r")],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert_clean_refusal(cli("run", "--poses", "10", "--validation-poses", "10", "--out", "r", *LM), "in use by another calsim process")
        assert list((work / "r").iterdir()) == []
    finally:
        holder.kill()
        holder.wait()


def test_a_run_folder_holding_only_a_killed_writers_litter_is_reused(cli, work):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (work / "r").mkdir()
    litter = [work / "r" / f".run.rrd.{dead.pid}-deadbeef.partial", work / "r" / f".calsim-probe-{dead.pid}-deadbeef"]
    for path in litter:
        path.write_bytes(b"RRF2 torn")
    res = cli("run", "--poses", "10", "--validation-poses", "10", "--out", "r", *LM)
    assert res.code == 0, res.err
    assert not any(p.exists() for p in litter) and (work / "r" / "result.json").is_file()


def test_kill_9_between_writing_and_renaming_leaves_nothing_at_the_target(cli, work):
    """A writer killed after its partial file is complete, before the rename: the worst moment."""
    code = (
        "import os, signal, sys; from calsim.files import outputs; "
        "outputs._commit = lambda *a, **k: os.kill(os.getpid(), signal.SIGKILL); "
        "outputs.write_files({sys.argv[1]: 'x' * 100000})"
    )
    done = subprocess.run([sys.executable, "-c", code, "r.json"], cwd=work, timeout=CHILD_TIMEOUT_S)
    assert done.returncode == -signal.SIGKILL
    left = list(work.glob(".r.json.*.partial"))
    assert not (work / "r.json").exists() and len(left) == 1 and left[0].stat().st_size == 100000
    assert cli("calibrate", "m.csv", "--out", "r.json", *LM).code == 0  # the next writer removes the litter
    assert list(work.glob(".*.partial")) == [] and json.loads((work / "r.json").read_text())["method"] == "lm"


# ---------------------------------------------------------------- study files (items 6, 10, 18)

STUDY = ["--noise", "0", "--poses", "10,12", "--methods", "lm", "--runs", "1", "--workers", "1"]


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory) -> Path:
    from calsim.cli.main import main

    folder = tmp_path_factory.mktemp("audit-study") / "st"
    try:
        main(["study", *STUDY, "--out", str(folder), "--quiet"])
    except SystemExit as exc:
        assert exc.code in (0, None)
    return folder


def _copy_study(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for name in ("study.json", "results.csv"):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


def _rows_without_timings(folder: Path) -> dict:
    from calsim.optim.studies.results import read_results

    return {r.run_id: r.timeless() for r in read_results(folder)}


def _flip_high_bit(path: Path, line: int, column: int) -> None:
    lines = path.read_bytes().splitlines(keepends=True)
    damaged = bytearray(lines[line])
    damaged[column] |= 0x80
    lines[line] = bytes(damaged)
    path.write_bytes(b"".join(lines))


def test_flipped_high_bit_in_results_is_a_corrupt_line_redone(cli, finished_study, tmp_path):
    folder = _copy_study(finished_study, tmp_path / "st")
    _flip_high_bit(folder / "results.csv", 1, 20)
    res = cli("study", "--summary", folder, "--quiet")
    assert res.code == 0, res.err
    assert "1 of 2 runs finished" in (folder / "summary.md").read_text()
    res = cli("study", *STUDY, "--out", folder)
    assert res.code == 0, res.err
    assert "dropped 1 torn or corrupt line(s)" in res.err
    assert _rows_without_timings(folder) == _rows_without_timings(finished_study)


@pytest.mark.parametrize("damage", ["high bit", "one letter"])
def test_a_corrupt_results_header_is_named_and_repaired(cli, finished_study, tmp_path, damage):
    folder = _copy_study(finished_study, tmp_path / "st")
    path = folder / "results.csv"
    if damage == "high bit":
        _flip_high_bit(path, 0, 3)
    else:
        path.write_bytes(path.read_bytes().replace(b"run_id", b"run_ie", 1))
    assert cli("study", "--summary", folder, "--quiet").code == 0  # every row carries its own checksum
    res = cli("study", *STUDY, "--out", folder)
    assert res.code == 0, res.err
    assert "repaired the corrupt header of results.csv" in res.err and "2 already done" in res.err
    assert path.read_bytes().splitlines()[0] == (finished_study / "results.csv").read_bytes().splitlines()[0]


def test_another_versions_results_header_is_refused_as_such(cli, finished_study, tmp_path):
    folder = _copy_study(finished_study, tmp_path / "st")
    path = folder / "results.csv"
    lines = path.read_text().splitlines(keepends=True)
    lines[0] = lines[0].replace("run_id,", "", 1).replace("check", "extra_a,extra_b,check")
    path.write_text("".join(lines))
    before = path.read_bytes()
    assert_clean_refusal(cli("study", *STUDY, "--out", folder), "not a results file of this calsim version")
    assert path.read_bytes() == before


def test_a_forged_row_outside_the_grid_is_ignored_and_reported(cli, finished_study, tmp_path):
    from calsim.optim.studies.results import encode_row, read_results

    folder = _copy_study(finished_study, tmp_path / "st")
    forged = dataclasses.replace(read_results(folder)[0], run_id="00000000deadbeef")
    with open(folder / "results.csv", "a") as fh:
        fh.write(encode_row(forged))  # a valid checksum, a run id no run of the grid has
    res = cli("study", "--summary", folder, "--quiet")
    assert res.code == 0, res.err
    text = (folder / "summary.md").read_text()
    assert "2 of 2 runs finished" in text and "1 row(s) of results.csv are no run of this study" in text
    res = cli("study", *STUDY, "--out", folder)
    assert res.code == 0, res.err
    assert "ignored 1 row(s) of results.csv that are no run of this study" in res.err and "2 already done" in res.err


def test_a_study_recording_on_a_full_disk_is_a_clean_error(finished_study, work):
    """Item 12's other half: summary.rrd once hung on a full disk."""
    from calsim.cli.study_recording import write_recording
    from calsim.optim.studies.results import read_study_json
    from calsim.optim.studies.summary import cells, curves
    from calsim.optim.studies.results import read_results

    study = read_study_json(finished_study)
    table = cells(study, read_results(finished_study))
    with full_disk(work / "FULL", 4096) as folder:
        start = time.monotonic()
        with pytest.raises(InputError, match="No space left on device"):
            write_recording(folder / "summary.rrd", study, curves(study, table))
        assert time.monotonic() - start < CHILD_TIMEOUT_S
        assert_no_litter(folder)
        assert not (folder / "summary.rrd").exists()



def test_a_summary_written_meanwhile_is_replaced_by_the_studys_own(finished_study, tmp_path):
    """Summaries are derived files: another process's newer copy does not fail a finished study."""
    from calsim.optim.studies.summary import summarise_folder

    folder = _copy_study(finished_study, tmp_path / "st")
    outputs.begin_command()
    try:
        time.sleep(0.05)
        (folder / "summary.md").write_text("written by `study --summary` in another terminal\n")
        summarise_folder(folder, total_runs=2)
    finally:
        outputs.end_command()
    assert "2 of 2 runs finished" in (folder / "summary.md").read_text()


# ---------------------------------------------------------------- issue 17: the second audit (classes 1, 2, 3, 5, 6, 13, 14)


def _limited_file_size(nbytes: int):
    import resource

    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))  # `ulimit -f`: a late write fails


def test_a_run_whose_late_write_fails_leaves_nothing_and_the_retry_runs(cli, work):
    """Class 1: the recording (the largest file) passes the file-size limit after identification."""
    args = [sys.executable, "-m", "calsim.cli.main", "run", "--poses", "10", "--validation-poses", "10", "--out", "r", *LM]
    before = snapshot(work)
    done = subprocess.run(args, cwd=work, capture_output=True, text=True, timeout=CHILD_TIMEOUT_S, preexec_fn=_limited_file_size(64_000))
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [done.stderr.strip()], done.stderr
    assert "File too large" in done.stderr and "Traceback" not in done.stderr
    assert snapshot(work) == before  # no run folder, no partial file
    res = cli(*args[3:])  # the same command, without the limit
    assert res.code == 0, res.err
    assert sorted(p.name for p in (work / "r").iterdir()) == sorted(
        ["measurements.csv", "measurements.json", "validation.csv", "validation.json", "result.json", "calibrated.toml", "run.rrd"]
    )


def test_a_run_on_a_disk_that_fills_up_leaves_no_run_folder(cli, work):
    with full_disk(work / "FULL", 4096) as folder:
        assert_clean_refusal(cli("run", "--poses", "10", "--validation-poses", "10", "--out", folder / "run", *LM), "No space left on device")
        assert sorted(p.name for p in folder.iterdir()) == ["filler"]


def _during_identification(monkeypatch, action):
    """Run ``action`` when the identifier starts (the calibration is then under way)."""
    import calsim.optim.calibration as calibration

    real = calibration.identify

    def identify(*args, **kwargs):
        action()
        return real(*args, **kwargs)

    monkeypatch.setattr(calibration, "identify", identify)


def test_a_calibration_refused_at_the_end_writes_no_recording(cli, work, monkeypatch):
    """Class 2: another process writes r.json meanwhile; neither r.json's replacement nor c.rrd appear."""
    _during_identification(monkeypatch, lambda: (time.sleep(0.01), (work / "r.json").write_text("the other writer's\n")))
    res = cli("calibrate", "m.csv", "--out", "r.json", "--rrd", "c.rrd", *LM)
    assert_clean_refusal(res, "r.json was written by another process while this command ran")
    assert (work / "r.json").read_text() == "the other writer's\n"
    assert not (work / "c.rrd").exists() and not (work / "r-calibrated.toml").exists()
    assert_no_litter(work)


def test_ctrl_c_during_a_calibration_writes_no_recording(cli, work, monkeypatch):
    def interrupt():
        raise KeyboardInterrupt

    _during_identification(monkeypatch, interrupt)
    before = snapshot(work)
    res = cli("calibrate", "m.csv", "--out", "r.json", "--rrd", "c.rrd", *LM)
    assert res.code == 130 and "interrupted" in res.err
    assert snapshot(work) == before


def test_ctrl_c_during_a_comparison_writes_no_recording(cli, work, monkeypatch):
    import importlib

    compare = importlib.import_module("calsim.optim.studies.compare")  # the package exports a function of that name

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(compare, "compare_methods", interrupt)
    before = snapshot(work)
    res = cli("compare", "--data", "m.csv", "--methods", "lm", "--runs", "1", "--rrd", "c.rrd", "--out", "cmp", "--quiet")
    assert res.code == 130 and snapshot(work) == before


def test_a_target_with_a_future_time_stamp_is_replaced(cli, work):
    """Class 2: ``cp -p`` from a machine whose clock is ahead, rsync: a future mtime is no concurrent writer."""
    for name in ("r.json", "c.rrd"):
        (work / name).write_text("old\n")
        future = time.time() + 10 * 24 * 3600
        os.utime(work / name, (future, future))
    res = cli("calibrate", "m.csv", "--out", "r.json", "--rrd", "c.rrd", *LM)
    assert res.code == 0, res.err
    assert json.loads((work / "r.json").read_text())["method"] == "lm"
    verified = subprocess.run([str(RERUN), "rrd", "verify", str(work / "c.rrd")], capture_output=True, text=True)
    assert verified.returncode == 0, verified.stderr


def test_a_target_changed_after_the_check_is_still_not_replaced(cli, work, monkeypatch):
    """The pre-work check remembers the target; a change during the work is another writer's, whatever its time stamp."""
    (work / "r.json").write_text("old\n")
    past = time.time() - 3600

    def rewrite():
        (work / "r.json").write_text("the other writer's, with an old time stamp\n")
        os.utime(work / "r.json", (past, past))

    _during_identification(monkeypatch, rewrite)
    assert_clean_refusal(cli("calibrate", "m.csv", "--out", "r.json", *LM), "written by another process while this command ran")
    assert (work / "r.json").read_text().startswith("the other writer's")


# study folders edited by hand or damaged (classes 5 and 6)

STUDY_EDITS = [
    (lambda d: d["grid"].update(poses=[1_000_000_000]), "pose count must be an integer from 1 to 100000"),
    (lambda d: d.update(repeats=-1), "'repeats' and 'validation_poses' must be at least 1"),
    (lambda d: d["grid"].update(methods=["nope"]), "unknown method 'nope'"),
    (lambda d: d.update(seed="x"), "'seed' must be an integer"),
    (lambda d: d.pop("grid"), "'grid' and 'compliance_models' must be JSON objects"),
    (lambda d: d.pop("seed"), "differs in seed"),
    (lambda d: d["grid"].update(noise=[-1.0]), "noise"),
    (lambda d: d.update(validation_poses=1.5), "'validation_poses' must be an integer"),
    (lambda d: d["grid"].update(robots="kr10-paper"), "differs in grid"),
    (lambda d: d.update(compliance_models=[]), "must be JSON objects"),
]


@pytest.mark.parametrize("edit, expected", STUDY_EDITS, ids=[e for _, e in STUDY_EDITS])
def test_a_hand_edited_study_json_is_checked_as_the_command_line_checks_a_study(cli, finished_study, tmp_path, edit, expected):
    folder = _copy_study(finished_study, tmp_path / "st")
    doc = json.loads((folder / "study.json").read_text())
    edit(doc)
    (folder / "study.json").write_text(json.dumps(doc))
    before = snapshot(folder)
    assert_clean_refusal(cli("study", "--summary", folder, "--quiet"), expected)
    assert_clean_refusal(cli("study", "--out", folder, "--quiet"), expected)
    assert snapshot(folder) == before


def test_the_unedited_study_json_still_resumes(cli, finished_study, tmp_path):
    folder = _copy_study(finished_study, tmp_path / "st")
    res = cli("study", "--out", folder)
    assert res.code == 0 and "2 already done" in res.err, res.err


STUDY_DAMAGE = [
    ("results.csv", "directory", "results.csv is not a regular file"),
    (".lock", "directory", "cannot open the study lock file"),
    ("study.json", "directory", "not a study folder (no study.json)"),
    ("study.json", "not utf-8", "study.json: cannot read the file (not UTF-8 text)"),
    ("study.json", "deep", "study.json: not valid JSON (nested too deeply)"),
    ("study.json", "too large", "study.json: the file is larger than 16 MB"),
    ("results.csv", "too large", "results.csv: the results file is larger than 512 MB"),
]


@pytest.mark.parametrize("name, damage, expected", STUDY_DAMAGE, ids=[f"{n} {d}" for n, d, _ in STUDY_DAMAGE])
def test_a_damaged_study_folder_is_one_clean_line(cli, finished_study, tmp_path, name, damage, expected):
    from calsim.files import limits

    folder = _copy_study(finished_study, tmp_path / "st")
    path = folder / name
    if damage == "directory":
        if path.exists():
            path.unlink()
        path.mkdir()
    elif damage == "not utf-8":
        path.write_bytes(b"\xff\xfe{}")
    elif damage == "deep":
        path.write_text("[" * 100_000 + "]" * 100_000)
    else:
        limit = limits.MAX_RESULTS_BYTES if name == "results.csv" else limits.MAX_DOCUMENT_BYTES
        os.truncate(path, limit + 1)  # sparse; refused before it is read, never rewritten (it was dropped silently)
    def state():  # the folder's lock file (.lock, empty) may be created: every study folder has one
        files = snapshot(folder) if damage != "too large" else {p.name: p.stat().st_size for p in folder.iterdir()}
        return {k: v for k, v in files.items() if not (k == ".lock" and name != ".lock")}

    before = state()
    res = cli("study", *STUDY, "--out", folder, "--quiet")
    assert_clean_refusal(res, expected)
    assert state() == before
    if name != ".lock":
        assert_clean_refusal(cli("study", "--summary", folder, "--quiet"), expected.replace("not a study folder (no study.json)", "no study.json"))


def test_an_over_long_results_line_is_a_corrupt_line_redone(cli, finished_study, tmp_path):
    from calsim.files.limits import MAX_LINE_CHARS

    folder = _copy_study(finished_study, tmp_path / "st")
    lines = (folder / "results.csv").read_text().splitlines(keepends=True)
    (folder / "results.csv").write_text(lines[0] + lines[1] + "x" * (3 * MAX_LINE_CHARS) + "\n")
    res = cli("study", *STUDY, "--out", folder)
    assert res.code == 0, res.err
    assert "dropped 1 torn or corrupt line(s)" in res.err
    assert len(_rows_without_timings(folder)) == 2 and max(map(len, (folder / "results.csv").read_text().splitlines())) < MAX_LINE_CHARS


# view --web ends its server (class 13)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_free(port: int) -> bool:
    import socket

    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT], ids=["SIGTERM", "SIGHUP", "SIGINT"])
def test_view_web_ends_its_server_on_a_signal(tmp_path, sig):
    from calsim.cli.calibrate_cmd import execute_run
    import socket

    execute_run(tmp_path / "r", quiet=True, echo=False, method="lm", poses=10, validation_poses=10)
    web, grpc = _free_port(), _free_port()
    child = subprocess.Popen(
        [sys.executable, "-m", "calsim.cli.main", "view", "--web", str(tmp_path / "r" / "run.rrd"), "--web-port", str(web), "--grpc-port", str(grpc)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + CHILD_TIMEOUT_S  # a guard against a server that never starts; nothing is timed
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", web)) == 0:
                    break
            assert child.poll() is None, child.communicate()
            time.sleep(0.1)
        child.send_signal(sig)
        code = child.wait(timeout=CHILD_TIMEOUT_S)
    finally:
        if child.poll() is None:
            child.kill()
    assert code == 128 + sig
    assert "Traceback" not in child.stderr.read()
    assert _port_free(web) and _port_free(grpc)


# standard output that cannot be written (class 14)


@pytest.mark.parametrize("argv", [["robots"], ["methods"]], ids=["rich table", "typer.echo"])
def test_standard_output_on_a_full_device_is_one_line(work, argv):
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "calsim.cli.main", *argv], cwd=work, stdout=full, stderr=subprocess.PIPE, text=True, timeout=CHILD_TIMEOUT_S)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == ["calsim: error: cannot write to standard output: No space left on device"]


def test_a_writer_that_exited_unreaped_is_dead_and_a_running_one_alive():
    from calsim.files import partials

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        deadline = time.monotonic() + 30
        while not partials._zombie(child.pid) and time.monotonic() < deadline:  # exited, not yet reaped: a zombie
            time.sleep(0.01)
        assert partials._zombie(child.pid) and not partials._alive(child.pid)
    finally:
        child.wait()
    assert partials._alive(os.getpid()) and not partials._zombie(os.getpid())


# ---------------------------------------------------------------- issue 30 item 4: rows no run can have


@pytest.mark.parametrize("change", [{"nfev": -5}, {"nit": -1}, {"poses": 0}, {"data_seed": -1}, {"val_mean_mm": -0.5}, {"misfit_p_value": 1.5}, {"wall_s": -2.0}])
def test_a_row_with_impossible_values_and_a_valid_checksum_is_a_corrupt_line_redone(cli, finished_study, tmp_path, change):
    from calsim.optim.studies.results import encode_row, plausible, read_results

    folder = _copy_study(finished_study, tmp_path / "st")
    path = folder / "results.csv"
    rows = read_results(folder)
    assert all(plausible(r) for r in rows)
    lines = path.read_text().splitlines(keepends=True)
    forged = dataclasses.replace(rows[0], **change)
    lines[1] = encode_row(forged)  # a valid checksum: only the values betray it
    path.write_text("".join(lines))
    assert len(read_results(folder)) == len(rows) - 1
    res = cli("study", "--summary", folder, "--quiet")
    assert res.code == 0, res.err
    assert f"{len(rows) - 1} of {len(rows)} runs finished" in (folder / "summary.md").read_text()
    res = cli("study", *STUDY, "--out", folder)
    assert res.code == 0, res.err
    assert "dropped 1 torn or corrupt line(s)" in res.err
    assert _rows_without_timings(folder) == _rows_without_timings(finished_study)


# ---------------------------------------------------------------- issue 30 item 6: an address that is no Dask scheduler


@contextmanager
def _fake_server(reply: bytes | None):
    """A TCP server on 127.0.0.1 that writes ``reply`` to each connection (None: says nothing) and keeps it open."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held, stop = [], threading.Event()

    def serve():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            held.append(conn)
            if reply:
                conn.sendall(reply)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        thread.join()
        for conn in held:
            conn.close()
        server.close()


REMOTE = STUDY[: STUDY.index("--workers")]  # --workers is for local pools only


@pytest.mark.parametrize("reply, expected", [
    (b"SSH-2.0-OpenSSH_9.6\r\n", "is not a Dask scheduler: its first bytes are no Dask handshake"),
    (b"\xff" * 64, "its first bytes are no Dask handshake"),  # the exabyte frame length
    (b"\x10\x00\x00\x00\x00\x00\x00\x00" + b"\x00" * 16, "its first bytes are no Dask handshake"),  # a plausible length, no handshake
    (None, "no Dask handshake within 1 s (--dask-timeout-s)"),  # a server that waits for a request (HTTP)
], ids=["ssh", "huge-length", "no-handshake", "silent"])
def test_an_address_that_is_no_dask_scheduler_is_one_line(cli, tmp_path, reply, expected):
    with _fake_server(reply) as address:
        res = cli("study", *REMOTE, "--dask", address, "--dask-timeout-s", "1", "--out", tmp_path / "st")
    assert_clean_refusal(res, expected)
    assert not (tmp_path / "st").exists()


def test_a_closed_port_is_no_scheduler(cli, tmp_path):
    port = _free_port()
    assert_clean_refusal(cli("study", *REMOTE, "--dask", f"tcp://127.0.0.1:{port}", "--dask-timeout-s", "1", "--out", tmp_path / "st"), "no Dask scheduler answers at")


@pytest.mark.slow
def test_a_real_scheduler_passes_the_handshake_probe():
    import logging

    distributed = pytest.importorskip("distributed")
    from calsim.cli.dask_probe import probe_scheduler

    cluster = distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None,
                                       silence_logs=logging.ERROR, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    try:
        assert probe_scheduler(cluster.scheduler_address, 10.0) is None  # no InputError
    finally:
        cluster.close()


# ---------------------------------------------------------------- issue 30 item 5: SIGTERM to a study with workers


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_terminated_study_ends_like_an_interrupted_one(tmp_path, sig):
    """SIGTERM / SIGHUP mid-study: the pool is shut down (no "leaked semaphore objects"), exit 128 + signal,
    the finished rows are kept and the same command finishes the study."""
    grid = ["study", "--noise", "0", "--poses", "10,12,14,16", "--methods", "lm,pso", "--runs", "3", "--workers", "2", "--out", "st"]
    child = subprocess.Popen([sys.executable, "-m", "calsim.cli.main", *grid], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = tmp_path / "st" / "results.csv"
    deadline = time.monotonic() + CHILD_TIMEOUT_S  # a guard against a hung child only
    while child.poll() is None and time.monotonic() < deadline:
        if results.exists() and len(results.read_text().splitlines()) >= 2:  # a run is done: the workers are up
            break
        time.sleep(0.1)
    if child.poll() is not None:
        pytest.fail(f"the study ended before the signal: {child.stderr.read()}")
    child.send_signal(sig)
    out, err = child.communicate(timeout=CHILD_TIMEOUT_S)  # EOF once every holder of stderr, the resource tracker too, is gone
    assert child.returncode == 128 + sig, err
    assert "leaked" not in err and "Traceback" not in err, err
    assert "calsim: interrupted:" in err
    done = len(results.read_text().splitlines()) - 1
    finish = subprocess.run([sys.executable, "-m", "calsim.cli.main", *grid, "--quiet"], cwd=tmp_path, capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)
    assert finish.returncode == 0, finish.stderr
    assert len(results.read_text().splitlines()) - 1 == 24 and done < 24
