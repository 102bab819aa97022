"""`calsim study`: a small grid run to completion, killed and resumed, on Dask, and summarised."""

import dataclasses
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from calsim.cli import study_cmd  # noqa: F401  (registers the command)
from calsim.cli.main import main
from calsim.optim.studies.execution import FAULT_ENV, PoolExecutor
from calsim.optim.studies.runner import run_one
from calsim.optim.studies.summary import summarise_folder
from calsim.optim.result import StopReason
from calsim.optim.studies.records import RunRow
from calsim.optim.studies.results import ResultsFile, encode_row, read_results, read_study_json
from calsim.optim.studies.spec import build_study, expand
from calsim.files.exceptions import InputError
from cross_env import assert_rows_close

SMALL = ["--noise", "0,0.02", "--poses", "10,20", "--methods", "lm,pso", "--runs", "3"]  # 2 x 2 x 2 x 3 = 24 runs
SUBPROCESS_TIMEOUT_S = 300  # only a guard against a hung child; nothing is timed


def run_main(*args) -> int:
    try:
        main([str(a) for a in args])
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    return 0


def comparable(folder) -> dict:
    """run id -> row without the wall times (the only columns allowed to differ)."""
    return {r.run_id: r.timeless() for r in read_results(folder)}


def run_in_subprocess(args, fault: str, logs: Path) -> subprocess.CompletedProcess:
    """Run calsim in a child process (its own process group) with a fault injected."""
    # A job started in the background by a non-interactive shell inherits SIGINT as ignored, and
    # Python then installs no KeyboardInterrupt handler: restore it, as an interactive shell would.
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from calsim.cli import study_cmd; from calsim.cli.main import main; main(sys.argv[1:])"
    )
    env = {**os.environ, FAULT_ENV: fault}
    with open(logs / "stdout.txt", "w") as out, open(logs / "stderr.txt", "w") as err:
        proc = subprocess.Popen([sys.executable, "-c", code, *map(str, args)], env=env, start_new_session=True, stdout=out, stderr=err)
        try:
            proc.wait(timeout=SUBPROCESS_TIMEOUT_S)
        finally:
            try:  # the child's own group: its pool workers, should any outlive it
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return subprocess.CompletedProcess(proc.args, proc.returncode, (logs / "stdout.txt").read_text(), (logs / "stderr.txt").read_text())


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The small study run in one go on the local pool."""
    folder = tmp_path_factory.mktemp("study") / "reference"
    assert run_main("study", *SMALL, "--out", folder, "--quiet") == 0
    return folder


def test_small_study_holds_exactly_its_runs(reference):
    rows = read_results(reference)
    assert len(rows) == 24
    combos = sorted((r.noise, r.poses, r.method, r.repeat) for r in rows)
    assert combos == sorted(itertools.product([0.0, 0.02], [10, 20], ["lm", "pso"], range(3)))
    assert {r.run_id for r in rows} == {run.run_id for run in expand(read_study_json(reference))}
    assert all(r.status in (StopReason.CONVERGED, StopReason.MAX_ITERATIONS, StopReason.MAX_EVALUATIONS) and r.error == "" for r in rows)
    for r in rows:
        assert r.val_max_mm >= r.val_mean_mm > 0 and r.nfev > 0 and r.fitness_mm >= 0
    # one data set per (scenario, repeat): methods, noise levels and pose counts are paired
    assert len({(r.repeat, r.data_seed) for r in rows}) == 3
    assert len({r.method_seed for r in rows}) == 24


def test_each_run_carries_its_misfit_test(reference):
    header = (reference / "results.csv").read_text().splitlines()[0].split(",")
    assert "misfit_sigma_ratio" in header and "misfit_p_value" in header
    rows = read_results(reference)
    assert all(r.misfit_p_value is None and r.misfit_sigma_ratio is None for r in rows if r.noise == 0.0)  # noise-free: no test
    noisy = [r for r in rows if r.noise == 0.02 and r.method == "lm"]
    assert noisy and all(0 < r.misfit_p_value <= 1 and 0.5 < r.misfit_sigma_ratio < 1.6 for r in noisy)  # table2: the dh model holds it


def test_killed_study_resumes_to_the_same_results(reference, tmp_path):
    folder = tmp_path / "killed"
    killed = run_in_subprocess(["study", *SMALL, "--out", folder, "--quiet"], "torn-kill-after:7", tmp_path)
    assert killed.returncode == -signal.SIGKILL
    text = (folder / "results.csv").read_text()
    assert not text.endswith("\n")  # died in the middle of writing row 8
    assert len(read_results(folder)) == 7
    assert run_main("study", *SMALL, "--out", folder, "--quiet") == 0
    assert comparable(folder) == comparable(reference)
    assert (folder / "results.csv").read_text().count("\n") == 25  # header + 24, the torn line gone


def test_ctrl_c_keeps_finished_runs_and_rerunning_completes_them(reference, tmp_path):
    folder = tmp_path / "interrupted"
    stopped = run_in_subprocess(["study", *SMALL, "--out", folder], "interrupt-after:5", tmp_path)
    assert stopped.returncode == 130 and "interrupted" in stopped.stderr
    kept = comparable(folder)
    assert 5 <= len(kept) < 24 and all(comparable(reference)[k] == v for k, v in kept.items())
    assert (folder / "results.csv").read_text().endswith("\n")
    assert run_main("study", *SMALL, "--out", folder, "--quiet") == 0
    assert comparable(folder) == comparable(reference)


def test_worker_crash_is_resumed_by_rerunning(reference, tmp_path):
    folder = tmp_path / "crashed"
    victim = expand(read_study_json(reference))[9].run_id
    crashed = run_in_subprocess(["study", *SMALL, "--out", folder, "--quiet"], f"crash-worker:{victim}", tmp_path)
    assert crashed.returncode == 1 and "worker process died" in crashed.stderr
    assert victim not in comparable(folder)
    assert run_main("study", *SMALL, "--out", folder, "--quiet") == 0
    assert comparable(folder) == comparable(reference)


@pytest.mark.slow  # a dask LocalCluster's start-up and shutdown: 10-20 s of the default suite's time
def test_dask_local_cluster_gives_the_pool_rows(reference, tmp_path):
    import distributed  # noqa: F401  (a test dependency: fail, never skip, when it is missing)
    folder = tmp_path / "dask"
    assert run_main("study", *SMALL, "--out", folder, "--dask", "local", "--workers", 2, "--quiet") == 0
    assert comparable(folder) == comparable(reference)


def test_finished_study_reruns_nothing(reference, tmp_path, cli):
    folder = tmp_path / "again"
    shutil.copytree(reference, folder)
    before = (folder / "results.csv").read_bytes()
    res = cli("study", *SMALL, "--out", folder)
    assert res.code == 0, res.err
    assert "24 already done, 0 to run" in " ".join(res.err.split())
    assert (folder / "results.csv").read_bytes() == before
    # and `--out DIR` alone resumes the study stored there
    res = cli("study", "--out", folder, "--quiet")
    assert res.code == 0 and (folder / "results.csv").read_bytes() == before


def test_a_run_does_not_depend_on_the_rest_of_the_grid(reference, tmp_path):
    folder = tmp_path / "subset"
    assert run_main("study", "--noise", "0.02", "--poses", "20", "--methods", "lm", "--runs", 2, "--out", folder, "--workers", 1, "--quiet") == 0
    subset = comparable(folder)
    full = comparable(reference)
    assert len(subset) == 2 and all(full[run_id] == row for run_id, row in subset.items())


def test_refuses_to_resume_a_different_study(reference, tmp_path, cli):
    folder = tmp_path / "other"
    shutil.copytree(reference, folder)
    before = (folder / "results.csv").read_bytes()
    res = cli("study", "--noise", "0,0.03", "--poses", "10,20", "--methods", "lm,pso", "--runs", 3, "--out", folder)
    assert res.code == 2
    assert res.err.count("\n") == 1 and "holds a different study" in res.err and "noise" in res.err
    assert (folder / "results.csv").read_bytes() == before


def test_resume_drops_torn_and_corrupt_lines(tmp_path):
    folder = tmp_path / "rows"
    folder.mkdir()
    rows = [RunRow(f"{k:016x}", status=StopReason.CONVERGED, fitness_mm=0.1 * k) for k in range(4)]
    with ResultsFile(folder) as results:
        results.recover()
        for row in rows:
            results.append(row)
    lines = (folder / "results.csv").read_text().splitlines(keepends=True)
    lines[2] = lines[2].replace("0.1", "0.2")  # a damaged block in the middle
    lines[4] = lines[4][:20]  # a torn last line
    (folder / "results.csv").write_text("".join(lines))
    with ResultsFile(folder) as results:
        done, dropped = results.recover()
    assert dropped == 2 and sorted(done) == [rows[0].run_id, rows[2].run_id]
    assert [r.fitness_mm for r in read_results(folder)] == [0.0, 0.2]
    assert encode_row(rows[0]) in (folder / "results.csv").read_text()


def test_one_study_folder_admits_one_writer(tmp_path):
    with ResultsFile(tmp_path) as first:
        first.recover()
        with pytest.raises(InputError, match="in use"):
            with ResultsFile(tmp_path):
                pass


def test_interrupted_pool_keeps_the_runs_it_finished():
    runs = expand(build_study({"noise": [0.0, 0.01], "poses": [10, 20]}, {"repeats": 10}))  # 40 runs
    got = []

    def on_row(row):
        got.append(row)
        if len(got) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        PoolExecutor(2).run(runs, on_row)
    ids = [r.run_id for r in got]
    assert 3 <= len(ids) < len(runs) and len(set(ids)) == len(ids)


def test_summary_reports_every_cell_with_median_and_iqr(reference, tmp_path, cli):
    text = (reference / "summary.md").read_text()
    rows = read_results(reference)
    lm = [r.val_mean_mm for r in rows if r.method == "lm" and r.noise == 0.02 and r.poses == 20]
    q25, med, q75 = np.percentile(lm, [25, 50, 75])
    assert f"| lm | 0.02 | 20 | 3 | {med:.3g} [{q25:.3g}, {q75:.3g}] |" in text
    assert "## Held-out error vs noise" in text and "## Held-out error vs pose count" in text
    # lm at sigma = 0.02 mm reaches the scaled floor (0.024 mm at N = 20) within its spread
    assert 0.6 * 0.024 < med < 1.5 * 0.024
    folder = tmp_path / "copy"
    shutil.copytree(reference, folder)
    (folder / "summary.md").unlink()
    res = cli("study", "--summary", folder)
    assert res.code == 0
    assert (folder / "summary.md").read_text().split("\n")[1:] == text.split("\n")[1:]  # the title names the folder


def test_summary_recording_holds_the_curves(reference):
    from rerun.chunk import RrdReader

    path = reference / "summary.rrd"
    rerun = Path(sys.executable).with_name("rerun")  # the venv's, whether or not it is activated
    verify = subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True, env={**os.environ, "HOME": str(reference)})
    assert verify.returncode == 0, verify.stderr
    reader = RrdReader(path)
    assert [r.application_id for r in reader.recordings()] == ["calsim-study"] and reader.blueprints()
    paths = set(reader.store().schema().entity_paths())
    for method in ("lm", "pso"):
        assert {f"/study/noise_0.02/{method}/mean_mm", f"/study/poses_20/{method}/q75_mm"} <= paths
    assert "/study/noise_0.02/noise_floor/mean_mm" in paths
    series = {}
    for chunk in reader.stream().to_chunks():
        if chunk.entity_path == "/study/noise_0.02/lm/mean_mm" and not chunk.is_static:
            batch = chunk.to_record_batch().to_pydict()
            series.update(zip(batch["poses"], (v[0] for v in batch["Scalars:scalars"])))
    rows = read_results(reference)
    for n in (10, 20):
        want = np.median([r.val_mean_mm for r in rows if r.method == "lm" and r.noise == 0.02 and r.poses == n])
        assert series[n] == pytest.approx(want, rel=1e-12)


def test_a_failing_run_is_recorded_and_the_summary_counts_it(tmp_path):
    study = build_study({"poses": [10]}, {"repeats": 2})
    good, bad = expand(study)
    bad = dataclasses.replace(bad, params=tuple((k, "no-such-method" if k == "method" else v) for k, v in bad.params))
    row = run_one(bad)
    assert row.status is StopReason.FAILED and "no-such-method" in row.error and row.val_mean_mm is None
    (tmp_path / "study.json").write_text(json.dumps(study.to_json()))
    with ResultsFile(tmp_path) as results:
        results.recover()
        results.append(run_one(good))
        results.append(dataclasses.replace(row, method=good.param("method")))  # as if the registered method had failed
    summary = summarise_folder(tmp_path, total_runs=2)
    assert summary.cells[0].runs == 2 and summary.cells[0].failed == 1
    assert "2 of 2 runs finished, 1 failed" in (tmp_path / "summary.md").read_text()


def test_a_study_folder_written_by_the_previous_version_resumes_with_identical_rows(tmp_path, cli):
    """tests/data/study-before-0.2 was written by calsim at commit 9700787 (before the engine moved
    out of cli/): `calsim study --noise 0.01,tracker --poses 10 --methods lm,pso --runs 2`."""
    old = Path(__file__).resolve().parent / "data" / "study-before-0.2"
    folder = tmp_path / "old"
    shutil.copytree(old, folder)
    lines = (folder / "results.csv").read_text().splitlines(keepends=True)
    assert len(lines) == 9
    (folder / "results.csv").write_text("".join(lines[:6]))  # as if interrupted after 5 of 8 runs
    res = cli("study", "--out", folder, "--quiet")
    assert res.code == 0, res.err
    kept = (folder / "results.csv").read_text().splitlines(keepends=True)
    assert kept[:6] == lines[:6]  # old rows untouched, byte for byte
    assert_rows_close(comparable(folder), comparable(old))  # the redone runs give the old rows, up to another platform's rounding
    # within this environment the redone runs are bit-identical to the same study run in one go
    fresh = tmp_path / "fresh"  # the same study.json, every run done here
    shutil.copytree(old, fresh)
    (fresh / "results.csv").write_text(lines[0])
    assert cli("study", "--out", fresh, "--quiet").code == 0
    redone = set(comparable(old)) - {line.split(",", 1)[0] for line in lines[1:6]}
    assert len(redone) == 3
    assert {k: comparable(folder)[k] for k in redone} == {k: comparable(fresh)[k] for k in redone}
