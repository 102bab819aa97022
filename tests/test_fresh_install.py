"""What a fresh machine needs (issue 17): the pinned versions CI installs, the browser test's rule."""

import re
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _name(requirement: str) -> str:
    return re.split(r"[\s<>=!~\[;]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def test_constraints_pin_every_declared_dependency_exactly():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    declared = {_name(r) for r in project["dependencies"] + project["optional-dependencies"]["test"] + project["optional-dependencies"]["bench"]}
    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, sep, version = line.partition("==")
            assert sep and re.fullmatch(r"[0-9][0-9A-Za-z.+-]*", version), line  # exact versions only
            pins[name.lower().replace("_", "-")] = version
    assert declared <= pins.keys(), declared - pins.keys()


def test_ci_installs_with_the_constraints_and_requires_the_browser():
    script = (REPO / ".ci" / "run").read_text()
    assert 'pip install -c constraints.txt ".[test]"' in script
    runs = [line for line in script.splitlines() if "python -m pytest" in line and not line.lstrip().startswith("#")]
    assert runs and all(line.startswith("CALSIM_REQUIRE_BROWSER=1 python -m pytest") for line in runs), runs  # the default and the slow set
    assert any("-m slow" in line for line in runs) and any("-m slow" not in line for line in runs), runs
