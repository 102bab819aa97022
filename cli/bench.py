"""``calsim bench``: throughput and wall-time figures, written to a JSON file.

The measurements are the library's (optim/studies/bench_sections.py names each section's
function); this command parses the options, runs the sections, prints and writes the figures.
"""

from __future__ import annotations

import contextlib
import io
import json
import platform
from pathlib import Path
from typing import Annotated, Sequence

import typer

from calsim.files import outputs

from .app import app
from .defaults import QUIET_HELP


def run_in_process(args: Sequence[str]) -> None:
    """One ``calsim`` command inside this process, its output discarded (the ``recording`` section's hook)."""
    from .main import _register_commands  # the command's own module, as the entry point loads it

    _register_commands(list(args))
    with contextlib.redirect_stdout(io.StringIO()):
        app(args=list(args), standalone_mode=False)


@app.command()
def bench(
    out: Annotated[Path, typer.Option("--out", help="JSON file for the figures.")] = Path("bench.json"),
    repeats: Annotated[int, typer.Option(help="Timed repetitions per figure (median reported).")] = 200,
    only: Annotated[str, typer.Option(help="Comma-separated sections to run (default: all).")] = "",
    quiet: Annotated[bool, typer.Option(help=QUIET_HELP)] = False,
) -> None:
    """Measure throughput and wall times; print them and write them to --out."""
    from calsim.optim.studies.bench_sections import SECTIONS, run_section  # the engine: not for --help

    outputs.check_target(out)
    if repeats < 1:
        raise typer.BadParameter(f"--repeats must be at least 1, got {repeats}")
    names = [s.strip() for s in only.split(",") if s.strip()] or list(SECTIONS)
    unknown = [s for s in names if s not in SECTIONS]
    if unknown:
        raise typer.BadParameter(f"unknown bench section(s) {', '.join(unknown)}; choose from {', '.join(SECTIONS)}")
    results = {"machine": {"python": platform.python_version(), "processor": platform.processor(), "cpus": _cpus()}}
    for name in names:
        if not quiet:
            typer.echo(f"bench {name} ...")
        results[name] = run_section(name, repeats, run_command=run_in_process)
        if not quiet:
            typer.echo(json.dumps(results[name], indent=2))
    outputs.write_files({out: json.dumps(results, indent=2) + "\n"})
    typer.echo(f"wrote {out}")


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
