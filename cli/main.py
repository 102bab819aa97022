"""Entry point of the ``calsim`` command: builds the typer app and turns input errors into one line."""

from __future__ import annotations

import errno
import importlib
import os
import sys

import typer
from typer._click.exceptions import NoArgsIsHelpError

from calsim.files import outputs
from calsim.files.exceptions import InputError
from calsim.models import threads

from .app import EXIT_INPUT, EXIT_NO_COMMAND, app


def fail(message: str) -> None:
    """Print a one-line error and exit with the input-error code."""
    print(f"calsim: error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_INPUT)


# Command modules attach themselves to `app` on import; a command given on the command line needs
# only its own module (start-up time). A command missing here still works: all modules are loaded.
COMMAND_MODULES = {
    "run": "calibrate_cmd", "calibrate": "calibrate_cmd", "methods": "models_cmd", "models": "models_cmd",
    "compare": "compare_cmd", "robots": "data_commands", "simulate": "data_commands", "export-mjcf": "data_commands",
    "poses-evaluate": "evaluate_cmd", "frames-evaluate": "evaluate_cmd", "uncertainty-evaluate": "evaluate_cmd",
    "identifiability": "identifiability_cmd", "poses": "poses_cmd", "study": "study_cmd", "view": "view_cmd", "bench": "bench",
    "compensate": "compensate_cmd", "accuracy": "accuracy_cmd", "plan": "plan_cmd", "register": "register_cmd",
}
ALL_MODULES = ("accuracy_cmd", "bench", "calibrate_cmd", "compare_cmd", "compensate_cmd", "data_commands", "evaluate_cmd", "identifiability_cmd", "models_cmd", "plan_cmd", "poses_cmd",
               "register_cmd", "study_cmd", "view_cmd")


def _register_commands(args: list[str] | None = None) -> None:
    """Import the module of the command in ``args`` (all command modules for help or an unknown name)."""
    first = args[0] if args else None
    modules = [COMMAND_MODULES[first]] if first in COMMAND_MODULES else ALL_MODULES
    for name in modules:
        importlib.import_module(f"{__package__}.{name}")
    _in_workflow_order()


# `calsim --help` lists the commands in a user's order, grouped; a command missing here comes last
WORKFLOW = (
    ("1. measure: robots, data, poses", ("robots", "simulate", "plan", "poses", "identifiability", "export-mjcf")),
    ("2. calibrate", ("calibrate", "register", "models", "methods")),
    ("3. use the calibration", ("compensate", "accuracy")),
    ("4. review", ("view",)),
    ("5. experiments: compare identifiers, studies, benchmarks", ("run", "compare", "study", "poses-evaluate", "frames-evaluate", "uncertainty-evaluate", "bench")),
)


def _in_workflow_order() -> None:
    """Order the registered commands as WORKFLOW does and put each under its panel in the help."""
    order = {name: (k, panel) for k, (panel, names) in enumerate(WORKFLOW) for name in names}
    flat = [name for _, names in WORKFLOW for name in names]

    def name_of(info) -> str:
        return info.name or info.callback.__name__.replace("_", "-")

    def key(info):
        name = name_of(info)
        return flat.index(name) if name in order else len(flat)

    app.registered_commands.sort(key=key)
    for info in app.registered_commands:
        info.rich_help_panel = order.get(name_of(info), (None, "other"))[1]


# errors of writing to a stream: an OSError with one of these and no file name that reaches main()
# comes from standard output (stdout on /dev/full, a closed pipe); calsim's files report their own
STREAM_ERRNOS = {errno.ENOSPC, errno.EPIPE, errno.EFBIG, errno.EIO, errno.EDQUOT}


def main(argv: list[str] | None = None) -> None:
    try:
        os.getcwd()
    except OSError as exc:  # every relative path would fail later, deep in some library
        fail(f"the current folder cannot be used ({exc.strerror}; was it deleted?); cd into an existing folder")
    try:
        threads.check_thread_environment()  # before any command imports numba (models/threads.py)
    except InputError as exc:
        fail(str(exc))
    _register_commands(sys.argv[1:] if argv is None else argv)
    outputs.begin_command()  # files modified after this belong to other writers (files/outputs.py)
    try:
        _main(argv)
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG and exc.filename is not None:  # a path given on the command line
            fail(f"{exc.filename}: {exc.strerror}; file names are at most 255 bytes")
        if exc.errno not in STREAM_ERRNOS or exc.filename is not None:
            raise  # a bug: keep its traceback
        _silence_stdout()
        fail(f"cannot write to standard output: {exc.strerror}")
    finally:
        outputs.end_command()


def _silence_stdout() -> None:
    """Point fd 1 at /dev/null, so the interpreter's final flush of the dead stream raises nothing."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # captured or replaced streams (tests) have no fd
        pass


def _main(argv: list[str] | None) -> None:
    try:
        code = app(args=argv, standalone_mode=False)  # non-standalone: an Exit or Ctrl-C comes back as a code
    except InputError as exc:
        fail(str(exc))
    except NoArgsIsHelpError as exc:  # bare `calsim`: the help, then exit 2 as typer does on its own
        text = exc.format_message()  # empty with rich, which has printed the help on stdout already
        if text.strip():
            print(text, file=sys.stderr)
        raise SystemExit(EXIT_NO_COMMAND) from None
    except typer.Exit as exc:
        raise SystemExit(exc.exit_code) from None
    except typer.Abort:
        print("calsim: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except typer.TyperException as exc:  # usage errors: bad option values, unknown options
        fail(" ".join(exc.format_message().split()))
    except KeyboardInterrupt:
        print("calsim: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    if isinstance(code, int) and code != 0:
        if code == 130:
            print("calsim: interrupted", file=sys.stderr)
        raise SystemExit(code)


if __name__ == "__main__":
    main()
