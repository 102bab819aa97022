"""The documented examples run as written: every `calsim ...` line of a fenced block marked
``<!-- runnable -->`` in README.md and docs/*.md, in order, in an empty folder per file."""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
MARK = "<!-- runnable -->"
DATA_MARK = re.compile(r"<!-- runnable: (\S+) -->")  # a block run in a folder holding a copy of that repository folder
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def runnable_commands(text: str) -> list[str]:
    """The `calsim ...` lines of every fenced block that directly follows the marker (blank lines allowed)."""
    lines, commands, k = text.splitlines(), [], 0
    while k < len(lines):
        if lines[k].strip() == MARK or DATA_MARK.fullmatch(lines[k].strip()):
            k += 1
            while k < len(lines) and not lines[k].strip():
                k += 1
            assert k < len(lines) and lines[k].startswith("```"), f"{MARK} must be followed by a fenced block (line {k + 1})"
            k += 1
            while k < len(lines) and not lines[k].startswith("```"):
                if lines[k].strip().startswith("calsim "):
                    commands.append(lines[k].strip())
                k += 1
        k += 1
    return commands


def test_marker_parsing():
    text = f"intro\n{MARK}\n\n```bash\ncalsim methods\n# a comment\ncalsim robots\n```\n```bash\ncalsim not-marked\n```\n"
    assert runnable_commands(text) == ["calsim methods", "calsim robots"]
    assert runnable_commands("<!-- runnable: data/real/x -->\n```bash\ncalsim robots\n```\n") == ["calsim robots"]


def test_readme_has_runnable_examples():
    assert len(runnable_commands((REPO / "README.md").read_text())) >= 5


@pytest.mark.parametrize("doc", [d for d in DOCS if runnable_commands(d.read_text())], ids=lambda d: d.name)
def test_marked_examples_run_as_written(doc, tmp_path):
    env = dict(os.environ, HOME=str(tmp_path))  # the rerun CLI writes analytics config under HOME
    for folder in DATA_MARK.findall(doc.read_text()):
        shutil.copytree(REPO / folder, tmp_path / Path(folder).name)
    for line in runnable_commands(doc.read_text()):
        args = shlex.split(line)[1:]
        proc = subprocess.run([sys.executable, "-m", "calsim.cli.main", *args], cwd=tmp_path, capture_output=True, text=True, env=env)
        assert proc.returncode == 0, f"{doc.name}: `{line}` failed:\n{proc.stderr[-2000:]}"
