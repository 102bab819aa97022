"""The bad-input audit of issue 30 beyond URDF files (test_bad_input_urdf.py): ``calsim accuracy``'s
options (item 3), silent acceptances (item 4: a --sigma-column of 1e9 mm, garbage sidecar noise and
tracker, a no-length robot), the thread environment (item 5) and the mode of a replaced output
(item 6). Each row: one line, exit 2, the working folder unchanged.
"""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from audit_support import LM, assert_clean_refusal, snapshot, work  # noqa: F401  (work: a fixture)
from calsim.models.dataset import read_dataset

ACC = ["accuracy", "--out", "a.json"]

CASES = [
    # 3. accuracy: every option has a range, checked before any work
    ([*ACC, "--cycles", "1000000000"], "--cycles must be at most 10000"),
    ([*ACC, "--cycles", "1"], "--cycles must be at least 2"),
    ([*ACC, "--cycles", "-5"], "--cycles must be at least 2"),
    ([*ACC, "--poses", "100000000"], "--poses must be at most 100000"),
    ([*ACC, "--poses", "0"], "--poses must be at least 1"),
    ([*ACC, "--seed", "-1"], "--seed must be at least 0"),
    ([*ACC, "--seed", str(2**63)], "--seed must be at most"),
    ([*ACC, "--seed", str(10**30)], "--seed must be at most"),
    ([*ACC, "--backlash-deg", "11"], "--backlash-deg must be at most 10"),
    ([*ACC, "--backlash-deg", "-0.1"], "--backlash-deg must be at least 0"),
    ([*ACC, "--backlash-deg", "nan"], "--backlash-deg must be a finite number"),
    ([*ACC, "--encoder-step-deg", "inf"], "--encoder-step-deg must be a finite number"),
    ([*ACC, "--payload-kg", "1e308"], "--payload-kg must be at most"),
    ([*ACC, "--payload-kg", "-inf"], "--payload-kg must be a finite number"),
    ([*ACC, "--targets", "far.csv"], "point 2 (10000, 0, 0) mm lies 10000 mm from the arm's base (DH frame 0); kr10-paper reaches at most"),
    ([*ACC, "--targets", "deep.csv"], "unreachable (2 such points)"),
    ([*ACC, "--targets", "many.csv", "--cycles", "1000"], "1000 points x 1000 cycles is more than 200000"),
    # 6. a pose selection that would run for many minutes: a stated cap, before the pool is sampled
    (["poses", "--select", "2000", "--from", "100000", "--out", "q.csv"], "selecting 2000 of 100000 candidate poses is 2e+08 pairs, more than 5e+06"),
    (["poses", "--select", "101", "--from", "50000", "--out", "q.csv"], "choose from at most 49504 candidates"),
    (["poses", "--select", "2001", "--out", "q.csv"], "cannot select 2001 poses from a pool of 2000"),
    (["poses", "--select", "100", "--pool", "big-pool.csv", "--out", "q.csv"], "selecting 100 of 50001 pool poses"),
    # 4. silent acceptances
    (["calibrate", "sig.csv", "--sigma-column", "s_mm", "--out", "r.json", *LM], "holds a sigma of 1e+09 mm (data row 20); at most 1000 mm"),
    (["calibrate", "sig-m.csv", "--sigma-column", "s", "--units", "m", "--point-columns", "x,y,z", "--out", "r.json", *LM], "holds a sigma of 2000 mm"),
    (["calibrate", "sig-tiny.csv", "--sigma-column", "s_mm", "--out", "r.json", *LM], "holds a sigma of 1e-300 mm (data row 1); at least 1e-06 mm"),
    (["calibrate", "m.csv", "--noise-mm", "1e-300", "--out", "r.json", *LM], "--noise-mm must be at least 1e-06 mm"),
    (["calibrate", "m.csv", "--noise-mm", "5e-324", "--out", "r.json", *LM], "--noise-mm must be at least 1e-06 mm"),
    (["models", "--select", "m.csv", "--noise-mm", "1e-9"], "--noise-mm must be at least 1e-06 mm"),
    (["calibrate", "noise-str.csv", "--out", "r.json", *LM], "noise must be an object with model = 'isotropic' or 'tracker', got 'loud'"),
    (["calibrate", "noise-model.csv", "--out", "r.json", *LM], "noise must be an object with model"),
    (["calibrate", "noise-neg.csv", "--out", "r.json", *LM], "noise sigma_mm must be a number from 0 to 1000"),
    (["calibrate", "noise-text.csv", "--out", "r.json", *LM], "noise sigma_mm must be a number"),
    (["calibrate", "noise-none.csv", "--out", "r.json", *LM], "an isotropic noise needs sigma_mm"),
    (["calibrate", "noise-tracker.csv", "--out", "r.json", *LM], "noise radial_a_um must be a number from 0 to 1e+06"),
    (["calibrate", "tracker-far.csv", "--out", "r.json", *LM], "tracker must hold position_mm = three numbers within 100000 mm"),
    (["calibrate", "tracker-text.csv", "--out", "r.json", *LM], "tracker must hold position_mm"),
    (["calibrate", "tracker-rpy.csv", "--out", "r.json", *LM], "tracker rpy_deg must be three angles"),
    (["calibrate", "m.csv", "--robot", "zero.toml", "--out", "r.json", *LM], "has no length"),
    (["calibrate", "m.csv", "--robot", "tiny.toml", "--out", "r.json", *LM], "add up to 0.0006 mm, so its target never leaves one point"),
]


@pytest.fixture
def files(work):
    data = read_dataset(work / "m.csv")
    q, p = data.q_deg, data.points_mm
    head = ",".join([f"q{i}_deg" for i in range(1, 7)] + ["x_mm", "y_mm", "z_mm"])

    def table(extra_name, extra, points=p):
        rows = [",".join(repr(float(v)) for v in (*a, *b, c)) for a, b, c in zip(q, points, extra)]
        return "\n".join([head + "," + extra_name, *rows]) + "\n"

    sig = np.full(len(q), 0.01)
    sig[-1] = 1e9
    (work / "sig.csv").write_text(table("s_mm", sig))
    (work / "sig-tiny.csv").write_text(table("s_mm", np.full(len(q), 1e-300)))
    (work / "sig-m.csv").write_text(table("s", np.full(len(q), 2.0), p / 1000).replace(head, head.replace("_mm", "")))
    side = json.loads((work / "m.json").read_text())
    edits = {
        "noise-str": {"noise": "loud"},
        "noise-model": {"noise": {"model": "quiet", "sigma_mm": 0.01}},
        "noise-neg": {"noise": {"model": "isotropic", "sigma_mm": -1}},
        "noise-text": {"noise": {"model": "isotropic", "sigma_mm": "0.01"}},
        "noise-none": {"noise": {"model": "isotropic"}},
        "noise-tracker": {"noise": {"model": "tracker", "transverse_a_um": 15, "transverse_b_um_per_m": 6, "radial_a_um": 1e300, "radial_b_um_per_m": 1}},
        "tracker-far": {"tracker": {"position_mm": [1e9, 0, 0]}},
        "tracker-text": {"tracker": "here"},
        "tracker-rpy": {"tracker": {"position_mm": [2500, 1500, 500], "rpy_deg": [0, 0, "x"]}},
    }
    for stem, change in edits.items():
        (work / f"{stem}.csv").write_bytes((work / "m.csv").read_bytes())
        (work / f"{stem}.json").write_text(json.dumps({**side, **change}))
    (work / "big-pool.csv").write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n" + "0,-90,90,0,10,0\n" * 50001)
    (work / "far.csv").write_text("x_mm,y_mm,z_mm\n1000,0,800\n10000,0,0\n")
    (work / "deep.csv").write_text("x_mm,y_mm,z_mm\n0,0,1e5\n0,-1e5,0\n")
    (work / "many.csv").write_text("x_mm,y_mm,z_mm\n" + "1000,0,800\n" * 1000)
    row = "[[joint]]\na_mm = {a}\nalpha_deg = 90.0\nd_mm = 0.0\ntheta_offset_deg = 0.0\nmin_deg = -90.0\nmax_deg = 90.0\n\n"
    (work / "zero.toml").write_text('name = "zero"\n\n' + row.format(a=0.0) * 6)
    (work / "tiny.toml").write_text('name = "tiny"\n\n' + row.format(a=1e-4) * 6)
    return work


@pytest.mark.parametrize("argv, expected", CASES, ids=[" ".join(a)[:70] for a, _ in CASES])
def test_bad_options_and_values_are_refused_cleanly(cli, files, argv, expected):
    before = snapshot(files)
    assert_clean_refusal(cli(*argv), expected)
    assert snapshot(files) == before


@pytest.mark.parametrize("name, value, expected", [
    ("NUMBA_NUM_THREADS", "0", "NUMBA_NUM_THREADS='0' in the environment"),
    ("NUMBA_NUM_THREADS", "-3", "whole number of threads from 1 to 1024"),
    ("NUMBA_NUM_THREADS", "abc", "NUMBA_NUM_THREADS='abc'"),
    ("NUMBA_NUM_THREADS", "100000", "from 1 to 1024"),
    ("CALSIM_THREADS", "0", "CALSIM_THREADS='0' in the environment"),
    ("CALSIM_THREADS", "two", "CALSIM_THREADS='two'"),
])
def test_a_bad_thread_count_in_the_environment_is_one_line(cli, work, monkeypatch, name, value, expected):
    """Checked before numba is imported: numba's own check is a traceback on import (0) or a warning (text)."""
    monkeypatch.setenv(name, value)
    before = snapshot(work)
    for argv in (["calibrate", "m.csv", "--out", "r.json", *LM], ["simulate", "--out", "s.csv"], ["robots"]):
        assert_clean_refusal(cli(*argv), expected)
    assert snapshot(work) == before


def test_valid_thread_counts_pass_the_check():
    from calsim.models.threads import check_thread_environment

    for environ in ({"NUMBA_NUM_THREADS": "2", "CALSIM_THREADS": "1"}, {"NUMBA_NUM_THREADS": "", "CALSIM_THREADS": " 4 "}, {}):
        assert check_thread_environment(environ) is None  # no InputError


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o444 | 0o200, 0o755])
def test_a_replaced_output_keeps_its_mode(cli, work, mode):
    """Item 6: an existing --out (and sidecar) is replaced by a file with the same permission bits."""
    for name in ("s.csv", "s.json"):
        (work / name).write_text("old\n")
        os.chmod(work / name, mode)
    res = cli("simulate", "--poses", "20", "--out", "s.csv")
    assert res.code == 0, res.err
    for name in ("s.csv", "s.json"):
        assert stat.S_IMODE(os.stat(work / name).st_mode) == mode
    assert read_dataset(work / "s.csv").n == 20


def test_a_new_output_gets_the_umask_mode(cli, work):
    old = os.umask(0o027)
    try:
        assert cli("simulate", "--poses", "20", "--out", "n.csv").code == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(work / "n.csv").st_mode) == 0o640


def test_the_partial_file_of_a_private_target_is_never_readable_by_others(work, monkeypatch):
    """While the content is written, the partial file of a 0600 target is 0600 already."""
    from calsim.files import outputs

    target = work / "secret.json"
    target.write_text("{}")
    os.chmod(target, 0o600)
    seen = []
    real_fdopen = os.fdopen

    def spy(fd, *args, **kwargs):
        seen.append(stat.S_IMODE(os.fstat(fd).st_mode))
        return real_fdopen(fd, *args, **kwargs)

    monkeypatch.setattr(outputs.os, "fdopen", spy)
    outputs.write_files({target: "{\"a\": 1}\n"})
    assert seen and all(m & 0o077 == 0 for m in seen)
    assert target.read_text() == "{\"a\": 1}\n" and stat.S_IMODE(os.stat(target).st_mode) == 0o600


@pytest.mark.slow
def test_a_sidecar_sigma_far_below_the_residual_is_not_tested_and_prints_no_infinity(cli, work):
    """A sidecar noise of 1e-300 mm (within its range, so read): the whitened residual overflows; the misfit test is
    not made (said so), the verdict says untested, no "infx", no RuntimeWarning, no traceback (issue 30 item 5)."""
    side = json.loads((work / "m.json").read_text())
    (work / "tiny.csv").write_bytes((work / "m.csv").read_bytes())
    (work / "tiny.json").write_text(json.dumps({**side, "noise": {"model": "isotropic", "sigma_mm": 1e-300}}))
    res = cli("calibrate", "tiny.csv", "--out", "r.json", "--method", "lm")
    assert res.code == 0, res.err
    text = res.out + res.err
    assert "infx" not in text and "inf" not in text.split() and "RuntimeWarning" not in text and "Traceback" not in text
    doc = json.loads((work / "r.json").read_text())
    assert doc["misfit"]["tested"] is False and any("overflows" in n for n in doc["misfit"]["notes"])
    assert doc["verdict"]["kind"] == "untested"


def test_a_target_the_arm_cannot_reach_is_stated_instead_of_a_ratio(cli, work):
    """A point inside the reach bound that the inverse kinematics cannot reach: named, no AP ratio."""
    (work / "t.csv").write_text("x_mm,y_mm,z_mm\n1000,0,800\n0,0,0\n")
    res = cli("accuracy", "--out", "a.json", "--cycles", "3", "--poses", "30", "--payload-kg", "-1", "--model", "joint-frames", "--targets", "t.csv")
    assert res.code == 0, res.err
    warnings = [line for line in res.err.splitlines() if line.startswith("calsim: warning: point 2 (0, 0, 0) mm was not reached")]
    assert len(warnings) == 1 and "point 1" not in res.err
    assert "not stated: 1 point(s) unreachable" in res.out and "/ predicted =" not in res.out
    doc = json.loads((work / "a.json").read_text())
    assert doc["sets"]["nominal"]["status"][1] != "ok" and len(doc["unreached"]) == 1


def test_quartiles_of_a_cell_skip_values_that_are_not_finite():
    """A run whose figure is not finite is left out of its cell's quartiles instead of making them nan (issue 30 item 5)."""
    import warnings

    from calsim.optim.studies.summary import _quartiles

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning either
        q = _quartiles([1.0, float("nan"), 3.0, None, float("inf"), 2.0])
        empty = _quartiles([float("nan")])
    assert (q.q25, q.median, q.q75) == (1.5, 2.0, 2.5)
    assert empty.median is None
