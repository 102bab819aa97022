"""The typer application object; command modules register on it."""

from importlib.metadata import PackageNotFoundError, version

import typer

app = typer.Typer(
    name="calsim",
    help="Robot kinematic-calibration testbed: a MuJoCo virtual laser tracker and identifiers.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)

EXIT_INPUT = 2  # bad input: one-line message, no traceback
EXIT_NO_COMMAND = 2  # bare `calsim`: the help, exit 2, as typer's own no_args_is_help does


def installed_version() -> str:
    """The installed calsim's version (the same text result.json records as calsim_version)."""
    try:
        return version("calsim")
    except PackageNotFoundError:
        return "unknown"


def _print_version(value: bool) -> None:
    if value:
        print(f"calsim {installed_version()}")
        raise typer.Exit(0)


@app.callback()
def _group(
    show_version: bool = typer.Option(False, "--version", is_eager=True, callback=_print_version, help="Print calsim's version and exit."),
) -> None:
    """Robot kinematic-calibration testbed: a MuJoCo virtual laser tracker and identifiers."""
    # a callback keeps `calsim` a group of commands even when main() registers only the one it runs
