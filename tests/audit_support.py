"""Shared pieces of the bad-input audit (test_bad_input.py) and the fault tests (test_faults.py).

A working folder holding every input a case may need, a snapshot of a folder to prove that
nothing was written or modified, the one-line-error check, and small tmpfs file systems (full,
read-only) mounted inside the tests.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import read_dataset


REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data"
PRESET = REPO / "models" / "presets" / "kr10-paper.toml"
RERUN = Path(sys.executable).with_name("rerun")
CHILD_TIMEOUT_S = 300  # a guard against a hung child only; nothing is timed against it


# ---------------------------------------------------------------- the working folder


@pytest.fixture
def work(tmp_path, monkeypatch) -> Path:
    """A folder holding the inputs every case may use, as the current directory."""
    for src, dst in (("table2-n20", "m"), ("table2-n20-val", "v")):
        for ext in (".csv", ".json"):
            (tmp_path / f"{dst}{ext}").write_bytes((DATA / f"{src}{ext}").read_bytes())
    (tmp_path / "arm.toml").write_bytes(PRESET.read_bytes())
    q = read_dataset(tmp_path / "m.csv").q_deg
    (tmp_path / "p.csv").write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in q))
    (tmp_path / "sub").mkdir()
    (tmp_path / "link.csv").symlink_to("m.csv")
    os.link(tmp_path / "m.csv", tmp_path / "hard.csv")
    robots = {
        "typo-tool.toml": PRESET.read_text().replace("offset_mm", "offst_mm"),
        "typo-top.toml": "tool_offset_mm = [30.0, 20.0, 100.0]\n" + PRESET.read_text(),  # top level: before any table
        "huge.toml": PRESET.read_text().replace("a_mm = 150.0", "a_mm = 1e300", 1),
    }
    for name, text in robots.items():
        (tmp_path / name).write_text(text)
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 4)
    # held-out sets of another campaign (issue 17): another robot, another simulated world
    meta = json.loads((tmp_path / "v.json").read_text())
    other_world = {**meta["true_world"], "dh_errors": [[v + 0.01 for v in row] for row in meta["true_world"]["dh_errors"]]}
    for stem, changed in (("k", {"robot": "kr10r1420"}), ("w", {"true_world": other_world, "true_error_table": other_world["dh_errors"]})):
        (tmp_path / f"{stem}.csv").write_bytes((tmp_path / "v.csv").read_bytes())
        (tmp_path / f"{stem}.json").write_text(json.dumps({**meta, **changed}))
    same = np.repeat(read_dataset(tmp_path / "m.csv").q_deg[:1], 20, axis=0)
    write_csv(tmp_path / "same.csv", same, np.tile([[900.0, 100.0, 800.0]], (20, 1)))
    big = read_dataset(tmp_path / "m.csv")
    write_csv(tmp_path / "far.csv", big.q_deg, np.full_like(big.points_mm, 1e308))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def write_csv(path: Path, q_deg, points) -> None:
    """A measurement CSV written by hand (write_dataset refuses some of what the tests need)."""
    head = [f"q{i + 1}_deg" for i in range(q_deg.shape[1])] + ["x_mm", "y_mm", "z_mm"]
    rows = [",".join(repr(float(v)) for v in (*a, *b)) for a, b in zip(q_deg, points)]
    path.write_text("\n".join([",".join(head), *rows]) + "\n")


def snapshot(folder: Path) -> dict:
    """Every entry under ``folder`` (hidden ones too): symlink target, file hash, or folder."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root) / name
            rel = str(path.relative_to(folder))
            if path.is_symlink():
                out[rel] = ("link", os.readlink(path))
            elif path.is_dir():
                out[rel] = ("dir",)
            elif not path.is_file():  # a FIFO or socket: reading it would block
                out[rel] = ("special", stat.S_IFMT(path.lstat().st_mode))
            else:
                out[rel] = ("file", hashlib.sha256(path.read_bytes()).hexdigest())
    return out


def assert_clean_refusal(res, expected: str) -> None:
    lines = res.err.strip().splitlines()
    assert res.code == 2, res.err
    assert len(lines) == 1 and lines[0].startswith("calsim: error: "), res.err
    assert expected in lines[0], lines[0]
    assert "Traceback" not in res.err + res.out



LM = ["--method", "lm", "--quiet"]


@contextmanager
def tmpfs(path: Path, options: str):
    """Mount a tmpfs at ``path`` for the test; fail (not skip) when that is impossible."""
    path.mkdir(exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.fail(f"cannot mount a tmpfs for the file-system fault tests ({done.stderr.strip()}); run them as root")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


@contextmanager
def full_disk(path: Path, leave: int = 0):
    """A 64 kB file system filled to the last byte, or to ``leave`` bytes (whole pages) before it."""
    with tmpfs(path, "size=64k") as folder:
        fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
        for size in (4096, 1):
            try:
                while True:
                    os.write(fd, b"\0" * size)
            except OSError:
                pass
        os.ftruncate(fd, max(os.fstat(fd).st_size - leave, 0))
        os.close(fd)
        yield folder


def assert_no_litter(folder: Path) -> None:
    left = [p.name for p in folder.rglob("*") if p.name.endswith((".partial", ".tmp")) or p.name.startswith(".calsim-probe")]
    assert left == []

