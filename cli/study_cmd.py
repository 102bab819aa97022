"""``calsim study``: a grid of calibration runs, parallel and resumable, then its summary.

    calsim study --noise 0,0.02 --poses 10,20 --methods lm,pso --runs 3 --out DIR
    calsim study --file study.toml --out DIR [--workers N | --dask ADDRESS | --dask local]
    calsim study --summary DIR

Everything the user can get wrong (the grid, the folder, the Dask address) is checked before the
folder is created or any run starts. Re-running the same command resumes: finished runs (rows of
DIR/results.csv) are skipped, a torn last row is redone.
"""

from __future__ import annotations

import sys
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from calsim.files.exceptions import InputError
from calsim.models.robot import robot_file, robot_ref

from . import options
from .app import app

console = Console(stderr=True)  # progress and messages on stderr, as in cli/output.py
from .defaults import QUIET_HELP, STUDY_FILE

GRID_OPTIONS = ("robots", "tool_offsets", "errors", "noise", "poses", "methods", "models", "compliance", "payload_kg", "encoder_step_deg", "backlash_deg")
SETTING_OPTIONS = {"runs": "repeats", "seed": "seed", "validation_poses": "validation_poses", "budget": "budget"}


def _split(text: str, sep: str = ",") -> list[str]:
    return [part.strip() for part in text.split(sep)] if text.strip() else []


def study_from_options(values: dict):
    """The ``Study`` of the command-line grid options (comma-separated lists)."""
    from calsim.optim.studies.spec import build_study

    grid = {}
    for name in GRID_OPTIONS:
        text = values.get(name)
        if text is None:
            continue
        key = "tool_offsets_mm" if name == "tool_offsets" else name
        grid[key] = _split(text, ";" if name == "tool_offsets" else ",")  # a tool offset holds commas
        if name == "tool_offsets":  # several targets inside one value: '|' on the command line, ';' in study files
            grid[key] = [v.replace("|", ";") for v in grid[key]]
    settings = {SETTING_OPTIONS[k]: v for k, v in values.items() if k in SETTING_OPTIONS and v is not None}
    return build_study(grid, settings)


def _progress(show: bool) -> Progress:
    return Progress(
        TextColumn("study"), BarColumn(), MofNCompleteColumn(), TextColumn("failed {task.fields[failed]}"),
        TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=console, disable=not show, transient=True,
    )


def _print_cells(cells) -> None:
    """The cells of a ``StudySummary``, one line each."""
    typer.echo("held-out error, mm (median over repeats [IQR]) against the noise floor:")
    for c in cells:
        p, q = dict(c.params), c.val_mean_mm
        med = "-" if q.median is None else f"{q.median:.4g} [{q.q25:.3g}, {q.q75:.3g}]"
        floor = "-" if c.floor_mm is None else f"{c.floor_mm:.3g}"
        extra = "" if p["compliance"] == "off" else f" compliance {p['compliance']} payload {p['payload_kg']:g} kg"
        extra += f" encoder {p['encoder_step_deg']:g} deg" if p["encoder_step_deg"] else ""
        extra += f" backlash {p['backlash_deg']:g} deg" if p["backlash_deg"] else ""
        typer.echo(f"  {p['method']:10s} noise {p['noise']!s:8s} poses {p['poses']:4d}{extra}: {med}  floor {floor}")


def _summarise(folder: Path, study, quiet: bool, ran: bool = False) -> None:
    from calsim.optim.studies.spec import expand
    from calsim.optim.studies.summary import summarise_folder

    from .study_recording import write_recording  # rerun

    summary = summarise_folder(folder, total_runs=len(expand(study)), recorder=write_recording)
    if not quiet:
        _print_cells(summary.cells)
    runs = f"{folder / STUDY_FILE}, {folder / 'results.csv'}, " if ran else ""
    typer.echo(f"wrote {runs}{folder / 'summary.md'}, {folder / 'summary.rrd'}")


@app.command()
def study(
    out: Annotated[Optional[Path], typer.Option("--out", help="Study folder (study.json, results.csv, summary.md, summary.rrd).")] = None,
    file: Annotated[Optional[Path], typer.Option("--file", help="TOML study file, instead of the grid options.")] = None,
    noise: Annotated[Optional[str], typer.Option(help="Noise: sigmas in mm and/or 'tracker', e.g. 0,0.01,0.02.")] = None,
    poses: Annotated[Optional[str], typer.Option(help="Identification pose counts, e.g. 10,20,50.")] = None,
    methods: Annotated[Optional[str], typer.Option(help="Methods (see `calsim methods`), e.g. lm,pso.")] = None,
    models: Annotated[Optional[str], typer.Option(help="Identification models (see `calsim models`), e.g. dh,dh-hayati,joint-frames+compliance (default dh).")] = None,
    errors: Annotated[Optional[str], typer.Option(help="Error sets: table2, zero, random:SEED[:LENGTH_MM[:ANGLE_RAD]], realistic[:SEED].")] = None,
    robots: Annotated[Optional[str], typer.Option(help="Robot presets or TOML files.")] = None,
    tool_offsets: Annotated[Optional[str], typer.Option(help="Tool offsets, ';'-separated: robot;30,20,100 (mm); several targets per pose as one value with '|' between them: 0,0,50|100,0,50|50,86.6,50.")] = None,
    compliance: Annotated[Optional[str], typer.Option(help="Joint compliance: off and/or kr10.")] = None,
    payload_kg: Annotated[Optional[str], typer.Option(help="Payload on the flange, kg (with compliance on).")] = None,
    encoder_step_deg: Annotated[Optional[str], typer.Option(help="Encoder quantisation steps, deg (0: exact).")] = None,
    backlash_deg: Annotated[Optional[str], typer.Option(help="Joint backlash, deg (0: none).")] = None,
    runs: Annotated[Optional[int], typer.Option(help="Repeats per cell (default 3).")] = None,
    seed: Annotated[Optional[int], typer.Option(help="Study seed; every run's seeds derive from it and its parameters.")] = None,
    validation_poses: Annotated[Optional[int], typer.Option(help="Held-out poses per run (default 200).")] = None,
    budget: Annotated[Optional[str], typer.Option(help="Fitness evaluations per run of a global method (default 40000), or 'paper': the configured iterations.")] = None,
    workers: Annotated[Optional[int], typer.Option(help="Local worker processes (default: one per core).")] = None,
    dask: Annotated[Optional[str], typer.Option(help="Run on a Dask cluster: a scheduler address, or 'local' for a LocalCluster.")] = None,
    dask_timeout_s: Annotated[float, typer.Option(help="Seconds to wait for the Dask scheduler and workers.")] = 5.0,
    summary: Annotated[Optional[Path], typer.Option("--summary", help="Only summarise this study folder.")] = None,
    quiet: Annotated[bool, typer.Option(help=QUIET_HELP)] = False,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
) -> None:
    """Run a grid of seeded calibrations (noise x poses x methods x error sets x joint effects), resumably."""
    options.check_ranges({"workers": workers, "dask_timeout_s": dask_timeout_s})
    # the engine (numba, scipy, MuJoCo) is imported when the command runs, not for --help
    from calsim.optim.studies.execution import DaskExecutor, PoolExecutor, StudyError, default_workers
    from calsim.optim.studies.results import check_folder, read_study_json
    from calsim.optim.studies.spec import load_study_file

    values = {k: v for k, v in locals().items() if k in GRID_OPTIONS or k in SETTING_OPTIONS}
    if tip_link or base_link:  # every URDF entry of --robots measures this chain (study.json records it)
        if not robots or not any(robot_file(r).lower().endswith(".urdf") for r in _split(robots)):
            raise InputError("--tip-link / --base-link need a URDF robot in --robots")
        values["robots"] = ",".join(robot_ref(r, tip_link, base_link) if robot_file(r).lower().endswith(".urdf") else r for r in _split(robots))
    given = [k for k, v in values.items() if v is not None]
    if summary is not None:
        if given or file is not None or out is not None or dask is not None or workers is not None:
            raise InputError("--summary DIR takes no other study options")
        _summarise(summary, read_study_json(summary), quiet)
        return
    if out is None:
        raise InputError("--out DIR is required (the study folder)")
    if file is not None and given:
        raise InputError(f"give the grid either in --file or as options, not both (got --{given[0].replace('_', '-')})")
    if file is not None:
        definition = load_study_file(file)
    elif not given and (out / STUDY_FILE).is_file():
        definition = read_study_json(out)  # `calsim study --out DIR` resumes DIR's own study
    else:
        definition = study_from_options(values)
    check_folder(out, definition)
    if dask is not None:
        if workers is not None and dask != "local":
            raise InputError("--workers applies to the local pool and --dask local, not to a remote cluster")
        if dask != "local":
            from .dask_probe import probe_scheduler

            probe_scheduler(dask, dask_timeout_s)  # before distributed reads a non-scheduler's bytes as frame lengths
        executor = DaskExecutor(dask, workers=default_workers() if workers is None else workers, timeout_s=dask_timeout_s)
    else:
        executor = PoolExecutor(default_workers() if workers is None else workers)
    say = (lambda text: None) if quiet else (lambda text: console.print(f"calsim study: {text}", soft_wrap=True))
    if executor.warning:
        console.print(f"[yellow]calsim: warning: {executor.warning}[/yellow]", soft_wrap=True)
    stopped: list[int] = []
    try:
        with _signals_as_interrupt(stopped):
            outcome = execute_study(definition, out, executor, show_progress=not quiet and sys.stderr.isatty(), say=say)
    except KeyboardInterrupt:
        raise SystemExit(128 + stopped[0] if stopped else 130) from None  # typer would turn it into a return value main() drops
    except StudyError as exc:
        console.print(f"calsim: {exc}; finished runs are kept in {out / 'results.csv'}: re-run the same command to finish", soft_wrap=True)
        raise SystemExit(1) from None  # not typer.Exit: main() runs typer with standalone_mode=False
    finally:
        executor.close()
    if outcome.failed:
        console.print(f"[yellow]calsim: warning: {outcome.failed} run(s) failed; see the error column of {out / 'results.csv'}[/yellow]", soft_wrap=True)
    _summarise(out, definition, quiet, ran=True)


STOP_SIGNALS = ("SIGTERM", "SIGHUP")  # ended like Ctrl-C: the pool shut down, its semaphores released, the rows kept


@contextmanager
def _signals_as_interrupt(stopped: list[int]):
    """Inside the block SIGTERM and SIGHUP raise KeyboardInterrupt (their numbers go to ``stopped``), so a
    terminated study ends as an interrupted one does instead of dying with its worker pool's resources
    left to the resource tracker ("leaked semaphore objects"). The previous handlers are restored after."""
    import signal

    if threading.current_thread() is not threading.main_thread():  # signal handlers belong to the main thread
        yield
        return

    def stop(signum, frame):
        stopped.append(signum)
        raise KeyboardInterrupt

    previous = {}
    for name in STOP_SIGNALS:
        if hasattr(signal, name):
            number = getattr(signal, name)
            previous[number] = signal.signal(number, stop)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def execute_study(study, folder: Path, executor, *, show_progress: bool = False, say=None):
    """``run_study`` with a progress bar on the terminal; its ``StudyOutcome``."""
    from calsim.optim.studies.study import run_study

    with _progress(show_progress) as bar:
        task = None

        def on_start(total: int, finished: int) -> None:
            nonlocal task
            task = bar.add_task("study", total=total, completed=finished, failed=0)

        def on_interrupt(done: int, total: int, path: Path) -> None:
            console.print(f"calsim: interrupted: {done} of {total} runs are in {path}; re-run the same command to finish", soft_wrap=True)

        return run_study(
            study, folder, executor, say=say, on_start=on_start,
            on_row=lambda row, outcome: bar.update(task, advance=1, failed=outcome.failed), on_interrupt=on_interrupt,
        )
