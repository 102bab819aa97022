"""``calsim view FILE.rrd``: open a recording in the Rerun viewer that ships with rerun-sdk."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path
from typing import Annotated

import typer

from calsim.models.exceptions import InputError

from .app import app


def viewer_command(path: Path) -> list[str]:
    """The viewer binary installed beside this Python (the rerun-sdk wheel ships it)."""
    binary = Path(sys.executable).with_name("rerun")
    found = str(binary) if binary.exists() else shutil.which("rerun")
    if found is None:
        raise InputError("the rerun viewer is not installed (pip install rerun-sdk)")
    return [found, str(path)]


@app.command()
def view(
    path: Annotated[Path, typer.Argument(help="Recording to open (.rrd).")],
    print_only: Annotated[bool, typer.Option("--print-command", help="Print the viewer command instead of running it.")] = False,
) -> None:
    """Open a recording in the Rerun viewer (needs a display)."""
    if not path.is_file():
        raise InputError(f"no such recording: {path}")
    command = viewer_command(path)
    if print_only:
        typer.echo(" ".join(command))
        return
    raise SystemExit(subprocess.call(command))
