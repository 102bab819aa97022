import numpy as np
import pytest
import typer.main

from calsim.cli.main import main

_build_command = typer.main.get_command
_built_commands = {}


def _get_command_once(typer_instance):
    """typer.main.get_command, built once per set of registered commands.

    typer rebuilds the click command from the app's registrations on every call of the app
    (0.1-0.2 s with every command module loaded); a `calsim` process calls it once, the tests call
    the app in-process over a thousand times. The click command depends only on the registrations
    (each invocation makes its own click context), so it is rebuilt when they change.
    """
    key = (typer_instance, tuple(typer_instance.registered_commands), tuple(typer_instance.registered_groups), typer_instance.registered_callback)
    if key not in _built_commands:
        _built_commands[key] = _build_command(typer_instance)
    return _built_commands[key]


typer.main.get_command = _get_command_once


class CliResult:
    def __init__(self, code, out, err):
        self.code, self.out, self.err = code, out, err


@pytest.fixture
def cli(capsys):
    """Run the calsim app in-process; returns exit code, stdout, stderr."""

    def run(*args):
        code = 0
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
