"""The documented examples run as written: every `calsim ...` line of a fenced block marked
``<!-- runnable -->`` in README.md and docs/*.md, in order, in an empty folder per file.

The lines run in this process (the app's ``main``, as tests/conftest.py's ``cli`` fixture does):
what is checked is the command line as documented, not a process boundary, and a child process
would pay the start-up imports and numba cache loads again for every line. Lines with an option
from SLOW_OPTIONS run only in the slow set (`python -m pytest -m slow`, run by `.ci/run`).
"""

import re
import shlex
import shutil
from pathlib import Path

import pytest

from calsim.cli.main import main

REPO = Path(__file__).resolve().parent.parent
MARK = "<!-- runnable -->"
DATA_MARK = re.compile(r"<!-- runnable: (\S+) -->")  # a block run in a folder holding a copy of that repository folder
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
# twelve models cross-validated, about 10 s (tests/test_real_data.py marks the same check slow)
SLOW_OPTIONS = ("--model auto",)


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


def is_slow(line: str) -> bool:
    return any(f" {option} " in f" {line} " for option in SLOW_OPTIONS)


def run_as_written(doc: Path, folder: Path, monkeypatch, capsys, lines: list[str]) -> None:
    monkeypatch.chdir(folder)
    monkeypatch.setenv("HOME", str(folder))  # the rerun CLI writes analytics config under HOME
    for copied in DATA_MARK.findall(doc.read_text()):
        shutil.copytree(REPO / copied, folder / Path(copied).name)
    for line in lines:
        code = 0
        try:
            main(shlex.split(line)[1:])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        err = capsys.readouterr().err
        assert code == 0, f"{doc.name}: `{line}` failed:\n{err[-2000:]}"


def test_slow_lines_are_recognised():
    assert is_slow("calsim calibrate m.csv --model auto --out a.json") and is_slow("calsim calibrate m.csv --model auto")
    assert not is_slow("calsim calibrate m.csv --model auto-x") and not is_slow("calsim calibrate m.csv --model dh")


@pytest.mark.parametrize("doc", [d for d in DOCS if runnable_commands(d.read_text())], ids=lambda d: d.name)
def test_marked_examples_run_as_written(doc, tmp_path, monkeypatch, capsys):
    """Every documented line but the slow ones, in order."""
    run_as_written(doc, tmp_path, monkeypatch, capsys, [line for line in runnable_commands(doc.read_text()) if not is_slow(line)])


@pytest.mark.slow  # every line, the slow ones too: `python -m pytest -m slow` (CI runs it)
@pytest.mark.parametrize("doc", [d for d in DOCS if any(is_slow(c) for c in runnable_commands(d.read_text()))], ids=lambda d: d.name)
def test_marked_examples_run_as_written_with_their_slow_lines(doc, tmp_path, monkeypatch, capsys):
    run_as_written(doc, tmp_path, monkeypatch, capsys, runnable_commands(doc.read_text()))
