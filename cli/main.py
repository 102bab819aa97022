"""Entry point of the ``calsim`` command: builds the typer app and turns input errors into one line."""

from __future__ import annotations

import importlib
import sys

import typer
from typer._click.exceptions import NoArgsIsHelpError

from calsim.models import outputs
from calsim.models.exceptions import InputError

from .app import EXIT_INPUT, EXIT_NO_COMMAND, app


def fail(message: str) -> None:
    """Print a one-line error and exit with the input-error code."""
    print(f"calsim: error: {message}", file=sys.stderr)
    raise SystemExit(EXIT_INPUT)


# Command modules attach themselves to `app` on import; a command given on the command line needs
# only its own module (start-up time). A command missing here still works: all modules are loaded.
COMMAND_MODULES = {
    "run": "calibrate_cmd", "calibrate": "calibrate_cmd", "methods": "calibrate_cmd", "models": "calibrate_cmd",
    "compare": "compare_cmd", "robots": "data_commands", "simulate": "data_commands", "export-mjcf": "data_commands",
    "poses-evaluate": "evaluate_cmd", "frames-evaluate": "evaluate_cmd", "uncertainty-evaluate": "evaluate_cmd",
    "identifiability": "identifiability_cmd", "poses": "poses_cmd", "study": "study_cmd", "view": "view_cmd", "bench": "bench",
    "compensate": "compensate_cmd", "accuracy": "accuracy_cmd",
}
ALL_MODULES = ("accuracy_cmd", "bench", "calibrate_cmd", "compare_cmd", "compensate_cmd", "data_commands", "evaluate_cmd", "identifiability_cmd", "poses_cmd", "study_cmd", "view_cmd")


def _register_commands(args: list[str] | None = None) -> None:
    """Import the module of the command in ``args`` (all command modules for help or an unknown name)."""
    first = args[0] if args else None
    modules = [COMMAND_MODULES[first]] if first in COMMAND_MODULES else ALL_MODULES
    for name in modules:
        importlib.import_module(f"{__package__}.{name}")


def main(argv: list[str] | None = None) -> None:
    _register_commands(sys.argv[1:] if argv is None else argv)
    outputs.begin_command()  # files modified after this belong to other writers (models/outputs.py)
    try:
        _main(argv)
    finally:
        outputs.end_command()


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
