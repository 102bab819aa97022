"""Console side of calibrate / run / compare: progress bars, warnings, summary tables, result files."""

from __future__ import annotations

import json
import math
import sys
from contextlib import nullcontext
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn
from rich.text import Text
from rich.table import Table

from calsim.files import outputs

from calsim.models.dataset import Dataset
from calsim.models.robot import Robot
from calsim.optim.metrics import error_stats
from calsim.optim.budget import DEFAULT_BUDGET
from calsim.optim.calibration import Calibration, calibrate, prepare
from calsim.optim.problem import Problem
from calsim.optim.records import CalibrationRecord
from calsim.optim.registry import check_method_budget, get_method
from calsim.optim.misfit import format_misfit
from calsim.optim.uncertainty import format_summary

from .tables import emit


console = Console(stderr=True)


class BestColumn(ProgressColumn):
    """``best 3.12 mm`` once a method has reported a fitness; ``best -`` before (was "best nan mm")."""

    def render(self, task) -> Text:
        best = task.fields.get("best")
        finite = isinstance(best, (int, float)) and math.isfinite(best)
        return Text(f"best {best:.4g} mm" if finite else "best -")


def progress_bar(show: bool) -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        BestColumn(),
        TimeElapsedColumn(),
        console=console,
        disable=not show,
        transient=True,
    )


def calibrate_and_record(
    robot: Robot,
    dataset: Dataset,
    method: str,
    seed: int,
    *,
    validation: Dataset | None,
    show_progress=True,
    extra=None,
    rrd: Path | None = None,
    title: str = "calsim calibration",
    estimate: tuple[str, ...] = (),
    bounds=None,
    budget: int | None = DEFAULT_BUDGET,
    model="dh",
    fix=None,
    free=None,
    notes=(),
    noise_mm: float | None = None,
    ridge: float = 0.0,
    pending: dict | None = None,
) -> Calibration:
    """The library's ``calibrate`` with a progress bar, warnings on the terminal and an optional recording.

    ``model``: an identification model's name or a built model (optim/idmodels); ``fix`` / ``free``:
    parameter-name patterns (optim/selection.py). ``notes``: warnings of the reading (ignored
    columns), printed with the calibration's. ``noise_mm``: the stated measurement sigma for the
    misfit test (optim/misfit.py); ``ridge``: lambda of a ridge towards nominal (optim/model_selection.py).

    The data are checked before the recording opens. ``pending``: the recording's {path: bytes}
    are put there, for the caller to write with result.json (cli/recording.py); without it the
    recording is written when the calibration ends. An exception writes no recording.
    """
    get_method(method)  # unknown method: fail before any work
    if rrd is not None:
        from .recording import log_inputs, log_result, recording  # rerun: only when a recording is asked for
    prepared = prepare(robot, dataset, estimate=estimate, bounds=bounds, model=model, fix=fix, free=free)
    problem = prepared[0]
    check_method_budget(method, budget, problem.n_free)
    for w in notes:  # before a long run, so the user sees what was left out of the file
        console.print(f"[yellow]calsim: warning: {w}[/yellow]")
    with recording(rrd, pending=pending) if rrd is not None else nullcontext() as rec:
        if rec is not None:
            log_inputs(rec, problem, dataset)
        entry = get_method(method)
        with progress_bar(show_progress and sys.stderr.isatty()) as bar:
            task = bar.add_task(method, total=entry.identifier.planned_iterations(budget, problem.n_free), best=float("nan"))
            cal = calibrate(
                robot, dataset, method=method, seed=seed, validation=validation, estimate=estimate, bounds=bounds,
                callback=lambda i, best: bar.update(task, completed=i, best=best), extra=extra, model=model, budget=budget,
                prepared=prepared, fix=fix, free=free, noise_mm=noise_mm, ridge=ridge,
            )
        for w in cal.warnings:
            console.print(f"[yellow]calsim: warning: {w}[/yellow]")
        if rec is not None:
            summary = summary_markdown(robot, dataset, cal.record, validation, title, problem=cal.problem)
            log_result(rec, cal.problem, dataset, cal.result, cal.record, validation, summary)
    return cal


def write_json(path: Path, record: CalibrationRecord, also: dict[Path, str] | None = None) -> None:
    """result.json (the record's serialisation), together with ``also`` (path -> text), all or nothing."""
    outputs.write_files({Path(path): json.dumps(record.to_json(), indent=2) + "\n", **(also or {})})


def _summary_rows(robot: Robot, dataset: Dataset, record: CalibrationRecord, validation: Dataset | None, names: tuple[str, str], problem=None):
    """(set, model, stats, targets per pose) rows with the model the document was identified with (estimated frames included).

    stats["n"] counts measured points (pose x target); the tables show poses and targets apart.
    ``problem``: the problem it was identified on; default rebuilt from the record (dh model)."""
    if problem is None:
        problem = Problem.from_dataset(robot, dataset, estimate=tuple((record.frames or {}).get("estimated", ())))
    x = np.array([record.parameters[n] for n in problem.names], float)
    sets = [(names[0], dataset)] + ([(names[1], validation)] if validation is not None else [])
    for name, ds in sets:
        for model, vector in (("nominal", np.zeros_like(x)), ("calibrated", x)):
            yield name, model, error_stats(problem.for_dataset(ds).position_errors(vector)), ds.n_targets


def summary_table(robot: Robot, dataset: Dataset, record: CalibrationRecord, validation: Dataset | None, title: str, problem=None) -> Table:
    """Before / after errors (mm) on the identification and validation sets."""
    table = Table(title=title)
    rows = list(_summary_rows(robot, dataset, record, validation, ("identify", "validate"), problem))
    several = any(k > 1 for *_, k in rows)  # a targets column only when some set measures several
    for col in ("set", "poses", *(("targets",) if several else ()), "model", "mean mm", "rms mm", "max mm", "eq.(1) mm"):
        table.add_column(col, justify="right")
    for name, model, s, k in rows:
        counts = (str(s["n"] // k), *((str(k),) if several else ()))
        table.add_row(name, *counts, model, f"{s['mean_mm']:.4f}", f"{s['rms_mm']:.4f}", f"{s['max_mm']:.4f}", f"{s['fitness_mm']:.4f}")
    return table


def _md_value(value) -> str:
    """A table cell: numbers to 4 significant digits, lists joined, nothing Python-shaped."""
    if isinstance(value, bool) or value is None:
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_md_value(v) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{k} {_md_value(v)}" for k, v in value.items())
    return str(value).replace("|", "\\|")


def _md_table(mapping: dict, key: str = "setting", value: str = "value") -> list[str]:
    return [f"| {key} | {value} |", "| --- | --- |", *(f"| {k} | {_md_value(v)} |" for k, v in mapping.items())]


def summary_markdown(robot: Robot, dataset: Dataset, record: CalibrationRecord, validation: Dataset | None, title: str, problem=None) -> str:
    """The run's summary document: before/after table, identifiability, noise and configuration as tables."""
    tool = ", ".join(f"{v:g}" for v in robot.tool_offset_mm)
    lines = [f"# {title}", "", f"robot **{robot.name}**, tool offset ({tool}) mm, method **{record.method}**, seed {record.seed}", ""]
    rows = list(_summary_rows(robot, dataset, record, validation, ("identification", "validation"), problem))
    several = any(k > 1 for *_, k in rows)
    columns = ["set", "poses", *(["targets"] if several else []), "model", "mean mm", "rms mm", "max mm", "eq.(1) mm"]
    lines += ["| " + " | ".join(columns) + " |", "|" + " --- |" * len(columns)]
    for name, model, s, k in rows:
        counts = f"{s['n'] // k} | {k}" if several else f"{s['n']}"
        lines.append(f"| {name} | {counts} | {model} | {s['mean_mm']:.4f} | {s['rms_mm']:.4f} | {s['max_mm']:.4f} | {s['fitness_mm']:.4f} |")
    if record.validation is not None and record.validation.truth is not None:
        t = record.validation.truth
        lines += ["", f"validation against the true positions: mean {t.mean_mm:.4f} mm, max {t.max_mm:.4f} mm"]
    ident = record.identifiability
    cond = ident.get("condition_number")
    lines += [
        "",
        "## Identifiability",
        "",
        f"rank {ident['rank']} of {ident['n_params']}; not separately identifiable: {', '.join(ident['dependent']) or 'none'}; "
        f"unobservable: {', '.join(ident.get('unobservable', [])) or 'none'}",
        "",
        "identifiable combinations: " + ("; ".join(f"`{c}`" for c in ident.get("combinations", [])) or "none"),
        "",
        f"condition number (column-scaled) {_md_value(cond) if cond is not None else 'n/a'}",
        "",
    ]
    if ident.get("observability"):
        lines += _md_table(ident["observability"], "observability index", "value (larger is better)") + [""]
    if "noise" in record.extra:  # what calsim run recorded of the simulated noise
        noise = record.extra["noise"] if isinstance(record.extra["noise"], dict) else {"noise": record.extra["noise"]}
        lines += ["## Measurement noise", "", *_md_table(noise, "noise setting"), ""]
    lines += [
        "## Configuration",
        "",
        *_md_table(record.config, "hyperparameter"),
        "",
        f"nfev {record.nfev}, iterations {record.nit}, stop: {record.message}, wall {record.wall_s:.3f} s",
    ]
    return "\n".join(lines) + "\n"


def print_summary(robot, dataset, record: CalibrationRecord, validation, title, out=None, problem=None) -> None:
    con = Console(file=out)
    emit(summary_table(robot, dataset, record, validation, title, problem), con)
    ident = record.identifiability
    con.print(
        f"method {record.method}  seed {record.seed}  nfev {record.nfev}  wall {record.wall_s:.3f} s  "
        f"rank {ident['rank']}/{ident['n_params']}  not identifiable: {', '.join(ident['dependent']) or 'none'}",
        soft_wrap=True,  # one line each in a pipe: no hard breaks at 80 columns
    )
    if record.selection:
        fixed = record.selection["fixed"]
        con.print(f"fixed at nominal by --fix / --free ({len(fixed)}): {', '.join(fixed) or 'none'}", soft_wrap=True)
    if record.robust is not None:
        r = record.robust
        rows = ", ".join(str(i) for i in r["discounted"]) or "none"
        counted = f"{record.n_poses} poses" if record.n_targets == 1 else f"{record.n_rows} measured points ({record.n_poses} poses x {record.n_targets} targets)"
        con.print(f"robust: discounted {len(r['discounted'])} of {counted} (0-based rows: {rows}), beyond {r['threshold_mm']:.4g} mm = "
                  f"{record.config['threshold_sigmas']:g} x sigma {r['sigma_mm']:.4g} mm", highlight=False)
    uncertainty = format_summary(record)
    if uncertainty and record.uncertainty.get("evaluated_at") and problem is not None:
        uncertainty = label_polish_intervals(uncertainty, record, problem)
    if uncertainty:
        con.print(uncertainty, markup=False, highlight=False, soft_wrap=True)  # intervals print as [lo, hi]: not rich markup
    misfit = format_misfit(record)
    if misfit:
        con.print(misfit, markup=False, highlight=False, soft_wrap=True)
    if record.validation is not None and record.validation.truth is not None:
        t = record.validation.truth
        con.print(f"validation against the true positions (no measurement noise): mean {t.mean_mm:.4f} mm, max {t.max_mm:.4f} mm", soft_wrap=True)


def label_polish_intervals(text: str, record: CalibrationRecord, problem: Problem) -> str:
    """The uncertainty lines of a method that does not end at a least-squares optimum, labelled as the
    polish's (optim/covariance_point.py), each quantity with its value at the saved answer beside it.

    ``text``: optim/uncertainty.format_summary's lines; ``problem``: the problem identified on.
    """
    from calsim.optim.uncertainty import basis_and_quantities

    x = np.array([record.parameters[n] for n in problem.names], float)  # the saved answer
    saved = {label: float(c @ x) for label, c in basis_and_quantities(problem)[1]}
    lines = text.split("\n")
    lines[0] = (f"{lines[0]}, at the Gauss-Newton polish of {record.method}'s answer (the least-squares optimum near it); "
                f"'saved' is the value in result.json ({record.method}'s answer)")
    for k, line in enumerate(lines[1:], 1):  # "  <label padded> <estimate> ..."; labels may hold spaces ("dd2 + dd3")
        found = [label for label in saved if line.startswith(f"  {label} ")]
        if found and not line.startswith("  note:"):
            lines[k] = f"{line}  saved {saved[max(found, key=len)]:.4g}"
    return "\n".join(lines)


def held_out_figures(record: CalibrationRecord) -> str:
    """'held-out mean 0.0123 mm, RMS 0.0150 mm, max 0.0301 mm (200 points); ' for the closing line of a --quiet run, '' without a held-out set."""
    v = record.validation
    if v is None or not v.n:
        return ""
    angle = "" if v.rot_rms_deg is None else f", orientation RMS {v.rot_rms_deg:.4g} deg"
    return f"held-out mean {v.mean_mm:.4g} mm, RMS {v.rms_mm:.4g} mm, max {v.max_mm:.4g} mm{angle} ({v.n} points); "


def print_verdict(record: CalibrationRecord) -> None:
    """The calibration's one verdict line (optim/verdict.py), last before the files written, on stderr, even with --quiet."""
    verdict = record.verdict
    if not verdict:
        return
    ok = verdict["kind"] == "fits-noise"
    console.print(verdict["line"], style=None if ok else "yellow", markup=False, highlight=False, soft_wrap=True)
