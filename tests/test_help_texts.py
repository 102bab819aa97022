"""Help texts in a user's words: no source files, no option the command lacks, the workflow's order (issue 29)."""

import re

import pytest
from typer.main import get_command

from calsim.cli import main as entry

OPTION = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")
SOURCE = re.compile(r"\b[\w/]+\.py\b")


def commands():
    entry._register_commands(None)
    return get_command(entry.app).commands


def texts(command):
    """(where, text) of the command's help and every option's."""
    yield "the command", command.help or ""
    for param in command.params:
        yield param.name, getattr(param, "help", "") or ""


def options_of(command) -> set[str]:
    return {o for p in command.params for o in [*getattr(p, "opts", ()), *getattr(p, "secondary_opts", ())]}


@pytest.mark.parametrize("name", sorted(commands()))
def test_help_names_no_source_file_and_only_options_the_command_has(name):
    command = commands()[name]
    have = options_of(command)
    problems = [(where, found) for where, text in texts(command) for found in SOURCE.findall(text)]
    problems += [(where, found) for where, text in texts(command) for found in OPTION.findall(text) if found not in have]
    assert not problems, f"calsim {name}: {problems}"


def test_the_audit_finds_what_it_looks_for():
    class Fake:
        help = "see models/urdf_chain.py; --nope"
        params = []

    assert [f for _, t in texts(Fake) for f in SOURCE.findall(t)] == ["models/urdf_chain.py"]
    assert [f for _, t in texts(Fake) for f in OPTION.findall(t) if f not in options_of(Fake)] == ["--nope"]


def test_commands_are_listed_in_the_workflow_order():
    listed = list(commands())
    wanted = [name for _, names in entry.WORKFLOW for name in names if name in listed]
    assert listed[: len(wanted)] == wanted
    assert listed.index("simulate") < listed.index("calibrate") < listed.index("compensate") < listed.index("view")
