"""The summary of a study folder: per-cell medians and IQRs, curves against the noise floor.

A cell is one combination of axis values; its runs are the repeats. The figure of merit is the
held-out error: the mean over the held-out poses of |calibrated model - true position| (noise
free), in mm. The noise floor of a cell is predicted for its own configuration (robot, tool
offset, pose count, poses): the linearised held-out error of optim/uncertainty.py at the cell's
equivalent noise sigma, on the poses of its first FLOOR_REPEATS runs (median), with the `dh` model.
For kr10-paper at the flange centre it reproduces docs/design.md's measured 0.012 mm (N = 20,
sigma = 0.01 mm); the tests check it against repeated runs on another robot and tool offset.

Writes DIR/summary.md and DIR/summary.json (``StudySummary.to_json()``, records.py); the Rerun
recording is ``study_recording``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from calsim.files import outputs

from calsim.optim.studies.definition import Study
from calsim.optim.studies.folder import SUMMARY_JSON, SUMMARY_MD, SUMMARY_RRD
from calsim.optim.studies.results import read_results, read_study_json
from calsim.optim.studies.records import STATS, CellSummary, EffectComparison, Quartiles, RunRow, StudySummary
from calsim.optim.studies.runner import predicted_floor_mm
from calsim.optim.studies.spec import AXIS_COLUMNS, AXIS_KEYS, Run, expand

FLOOR_REPEATS = 3  # runs of a cell whose poses the predicted floor is computed on
CORE = ("method", "noise", "poses")  # the axes the curves run along or split by
SCENARIO_AXES = tuple(c for c in AXIS_COLUMNS if c not in CORE)
NO_EFFECTS = {"compliance": "off", "payload_kg": 0.0, "encoder_step_deg": 0.0, "backlash_deg": 0.0}


def noise_floor_mm(runs: list[Run], sigma_mm: float) -> float | None:
    """Median predicted floor over the first FLOOR_REPEATS of a cell's runs, mm."""
    floors = [predicted_floor_mm(run, sigma_mm) for run in runs[:FLOOR_REPEATS]]
    floors = [f for f in floors if f is not None]
    return float(np.median(floors)) if floors else None


def _quartiles(values) -> Quartiles:
    v = np.asarray([x for x in values if x is not None], float)
    v = v[np.isfinite(v)]  # a run without a finite figure has none to rank (printed "nan [nan, nan]" before)
    if v.size == 0:
        return Quartiles()
    q25, med, q75 = np.percentile(v, [25, 50, 75])
    return Quartiles(median=float(med), q25=float(q25), q75=float(q75))


def has_effects(params: dict) -> bool:
    return any(params[k] != v for k, v in NO_EFFECTS.items())


def cells(study: Study, rows: list[RunRow]) -> list[CellSummary]:
    """Per cell, in grid order: its axis values, run counts and quartiles of every statistic."""
    order = {col: {v: i for i, v in enumerate(study.values(key))} for key, col in zip(AXIS_KEYS, AXIS_COLUMNS)}
    order["payload_kg"].setdefault(0.0, -1)  # cells with compliance off carry payload 0 (spec.expand)
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        key = tuple(getattr(row, c) for c in AXIS_COLUMNS)
        if all(k in order[c] for k, c in zip(key, AXIS_COLUMNS)):  # rows of this study only
            groups.setdefault(key, []).append(row)
    by_id = {run.run_id: run for run in expand(study)}
    out = []
    for key in sorted(groups, key=lambda k: tuple(order[c][v] for v, c in zip(k, AXIS_COLUMNS))):
        runs = groups[key]
        ok = [r for r in runs if not r.failed]
        stats = {stat: _quartiles(getattr(r, stat) for r in ok) for stat in STATS}
        sigma = stats["noise_sigma_mm"].median
        planned = sorted((by_id[r.run_id] for r in ok if r.run_id in by_id), key=lambda run: run.repeat)
        floor = None if sigma is None else noise_floor_mm(planned, sigma)
        out.append(CellSummary(tuple(zip(AXIS_COLUMNS, key)), len(runs), len(runs) - len(ok), **stats, floor_mm=floor))
    return out


def varying_scenario_axes(study: Study) -> list[str]:
    return [col for key, col in zip(AXIS_KEYS, AXIS_COLUMNS) if col in SCENARIO_AXES and study.varies(key)]


def scenario_of(params: dict, varying: list[str]) -> tuple:
    return tuple((c, params[c]) for c in varying)


def curves(study: Study, table: list[CellSummary]) -> dict:
    """{"vs_noise": {(scenario, poses): {method: [(sigma, cell)]}}, "vs_poses": {(scenario, noise): {method: [(N, cell)]}}}.

    Tracker-noise cells have no sigma on the noise axis and appear only in the cell table.
    """
    varying = varying_scenario_axes(study)
    vs_noise: dict = {}
    vs_poses: dict = {}
    for cell in table:
        p = dict(cell.params)
        scen = scenario_of(p, varying)
        if p["noise"] != "tracker":
            vs_noise.setdefault((scen, p["poses"]), {}).setdefault(p["method"], []).append((p["noise"], cell))
        vs_poses.setdefault((scen, p["noise"]), {}).setdefault(p["method"], []).append((p["poses"], cell))
    for group in (vs_noise, vs_poses):
        for methods in group.values():
            for points in methods.values():
                points.sort(key=lambda xc: xc[0])
    return {"vs_noise": vs_noise, "vs_poses": vs_poses}


def effect_comparisons(table: list[CellSummary]) -> list[EffectComparison]:
    """Cells with non-geometric effects on, against the same cell with them off and the floor."""
    by_params = {tuple(c.param(k) for k in AXIS_COLUMNS): c for c in table}
    out = []
    for cell in table:
        p = dict(cell.params)
        if not has_effects(p) or cell.val_mean_mm.median is None:
            continue
        base = by_params.get(tuple({**p, **NO_EFFECTS}[k] for k in AXIS_COLUMNS))
        on = cell.val_mean_mm.median
        off = None if base is None else base.val_mean_mm.median
        out.append(
            EffectComparison(
                params=cell.params,
                on_mm=on,
                off_mm=off,
                floor_mm=cell.floor_mm,
                excess_over_floor_mm=None if cell.floor_mm is None else on - cell.floor_mm,
                excess_over_off_mm=None if off is None else on - off,
                mismatch_mm=cell.mismatch_mm.median,
            )
        )
    return out


def _fmt(v, digits=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _iqr(q: Quartiles, digits=3) -> str:
    if q.median is None:
        return "-"
    return f"{_fmt(q.median, digits)} [{_fmt(q.q25, digits)}, {_fmt(q.q75, digits)}]"


def _label(scenario: tuple) -> str:
    return ", ".join(f"{k} {_fmt(v)}" for k, v in scenario) or "all"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def _cell_rows(table: list[CellSummary], varying: list[str]) -> list[str]:
    head = [*varying, "method", "noise", "poses", "runs", "held-out mean mm", "held-out max mm", "floor mm", "ratio",
            "param error mm", "mismatch mm", "median wall s"]
    rows = []
    for c in table:
        p, med, floor = dict(c.params), c.val_mean_mm.median, c.floor_mm
        runs = f"{c.runs - c.failed}" + (f" ({c.failed} failed)" if c.failed else "")
        rows.append([*(_fmt(p[v]) for v in varying), p["method"], _fmt(p["noise"]), str(p["poses"]), runs,
                     _iqr(c.val_mean_mm), _iqr(c.val_max_mm), _fmt(floor), _fmt(med / floor if med is not None and floor else None),
                     _fmt(c.param_rms_position_mm.median), _fmt(c.mismatch_mm.median), _fmt(c.wall_s.median)])
    return _table(head, rows)


def _curve_sections(study: Study, table: list[CellSummary]) -> list[str]:
    """One table per curve family: methods side by side along sigma or N, with the floor."""
    lines = []
    cv = curves(study, table)
    for kind, axis, fixed_name, what in (("vs_noise", "sigma mm", "poses", "noise"), ("vs_poses", "poses", "noise", "pose count")):
        for (scen, fixed), methods in cv[kind].items():
            xs = sorted({x for points in methods.values() for x, _ in points})
            if len(xs) < 2:  # a single point is no curve; the cell table has it
                continue
            rows = []
            for x in xs:
                at = [dict(points).get(x) for points in methods.values()]
                floor = next((c.floor_mm for c in at if c is not None), None)
                rows.append([_fmt(x), _fmt(floor), *(_iqr(c.val_mean_mm) if c else "-" for c in at)])
            lines += ["", f"## Held-out error vs {what} ({fixed_name} {_fmt(fixed)}; {_label(scen)})", ""]
            lines += _table([axis, "floor mm", *methods], rows)
    return lines


def _effect_section(table: list[CellSummary], varying: list[str]) -> list[str]:
    effects = effect_comparisons(table)
    if not effects:
        return []
    scenario = [c for c in varying if c not in NO_EFFECTS]  # e.g. errors: which arm the row is about
    head = [*scenario, "compliance", "payload kg", "encoder step deg", "backlash deg", "method", "noise", "poses", "effects on",
            "effects off", "floor", "excess over floor", "on / floor", "mismatch"]
    rows = []
    for e in effects:
        p = dict(e.params)
        rows.append([*(_fmt(p[c]) for c in scenario), p["compliance"], _fmt(p["payload_kg"]), _fmt(p["encoder_step_deg"]), _fmt(p["backlash_deg"]), p["method"],
                     _fmt(p["noise"]), str(p["poses"]), _fmt(e.on_mm), _fmt(e.off_mm), _fmt(e.floor_mm),
                     _fmt(e.excess_over_floor_mm), _fmt(e.on_mm / e.floor_mm if e.floor_mm else None), _fmt(e.mismatch_mm)])
    intro = ("How far the geometric-only calibration stays above the noise floor when the arm sags, has backlash or "
             "quantised encoders (held-out mean error, medians over repeats, mm).")
    return ["", "## Non-geometric effects", "", intro, "", *_table(head, rows)]


def markdown(study: Study, table: list[CellSummary], total_runs: int, title: str) -> str:
    done = sum(c.runs for c in table)
    failed = sum(c.failed for c in table)
    lines = [
        f"# {title}",
        "",
        f"{done} of {total_runs} runs finished, {failed} failed. Study seed {study.seed}, {study.repeats} repeats, "
        f"{study.validation_poses} held-out poses per run.",
        "",
        "Held-out error: mean over the held-out poses of |calibrated model - true position| (noise-free truth), mm; "
        "median over the repeats [interquartile range]. Floor: the held-out error the noise alone leaves, predicted for "
        "each cell's own robot, tool offset and poses (linearised least squares, optim/uncertainty.py) at the per-axis "
        "equivalent sigma of its noise model. "
        "Mismatch: the held-out error of the true DH table itself, the part no geometric calibration can remove.",
        "",
        "## Cells",
        "",
        *_cell_rows(table, varying_scenario_axes(study)),
        *_curve_sections(study, table),
        *_effect_section(table, varying_scenario_axes(study)),
    ]
    return "\n".join(lines) + "\n"


def summarise_folder(folder: Path, *, total_runs: int, title: str | None = None, recorder=None) -> StudySummary:
    """Write DIR/summary.md and summary.json (the summary's ``to_json()``); return the summary.

    ``recorder(path, study, curves)``, when given, writes DIR/summary.rrd (the CLI passes its Rerun
    writer; the library itself never imports rerun).
    """
    folder = Path(folder)
    study = read_study_json(folder)
    rows = read_results(folder)
    ours = read_results(folder, {run.run_id for run in expand(study)})
    table = cells(study, ours)
    summary = StudySummary(study, total_runs, tuple(table), tuple(effect_comparisons(table)), ignored_rows=len(rows) - len(ours))
    text = markdown(study, table, total_runs, title or f"calsim study: {folder.name}")
    if summary.ignored_rows:
        text += f"\n{summary.ignored_rows} row(s) of results.csv are no run of this study (their run ids are not in the grid) and were ignored.\n"
    outputs.write_files(
        {
            folder / SUMMARY_MD: text,
            folder / SUMMARY_JSON: json.dumps(summary.to_json(), indent=2) + "\n",
        },
        derived=True,  # a summary written meanwhile by `study --summary` is of the same folder
    )
    if recorder is not None:
        recorder(folder / SUMMARY_RRD, study, curves(study, table))
    return summary
