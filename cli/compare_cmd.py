"""``calsim compare``: the seed's Table 3 on one dataset, every method over repeated seeded runs."""

from __future__ import annotations

import csv
import io
import json
from contextlib import nullcontext
from itertools import combinations
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table
from scipy.stats import ranksums

from calsim.models.dataset import atomic_write_texts, check_writable, read_dataset
from calsim.models.error_sets import make_error_table
from calsim.models.exceptions import InputError
from calsim.models.robot import DEFAULT_ROBOT
from calsim.optim.metrics import position_errors, truth_errors
from calsim.optim.problem import Problem
from calsim.optim.registry import get_method
from calsim.optim.report import check_dataset
from calsim.sim.noise import IsotropicNoise
from calsim.sim.simulate import simulate

from . import options
from .app import app
from .pipeline import identify
from .recording import log_convergence, log_summary, recording

SEED_TABLE3 = {"pso": 5.39, "wpso": 4.02, "bpso": 4.58, "pso-aco": 3.12}  # the seed's "average adaptation"
DEFAULT_METHODS = "pso,wpso,bpso,pso-aco,lm"


def seed_case(robot):
    """The seed's Table-2 case as shipped in data/: 20 noise-free poses (seed 0), 200 held out (seed 1)."""
    table = make_error_table("table2", robot.n_joints)
    meta = {"error_set": "table2"}
    return (
        simulate(robot, table, 20, noise=IsotropicNoise(0.0), seed=0, extra_meta=meta),
        simulate(robot, table, 200, noise=IsotropicNoise(0.0), seed=1, extra_meta=meta),
    )


def compare_methods(robot, dataset, validation, names, runs, base_seed, *, show_progress=True, on_run=None):
    """Run each method `runs` times (seeds base_seed .. base_seed + runs - 1). Returns rows and raw results."""
    problem = Problem.from_dataset(robot, dataset)
    raw = {}
    for name in names:
        raw[name] = []
        for r in range(runs):
            seed = base_seed + r
            res = identify(problem, name, seed, show_progress=show_progress, label=f"{name} run {r + 1}/{runs}")
            val = position_errors(robot, res.x, validation) if validation is not None else None
            truth = truth_errors(robot, res.x, validation) if validation is not None else None
            raw[name].append({"seed": seed, "result": res, "val_mean": None if val is None else float(val.mean()), "truth_mean": None if truth is None else float(truth.mean())})
            if on_run is not None:
                on_run(name, r, res)
    return summarise(raw), raw


def summarise(raw: dict) -> list[dict]:
    rows = []
    for name, runs in raw.items():
        f = np.array([r["result"].fun for r in runs])
        val = [r["val_mean"] for r in runs if r["val_mean"] is not None]
        truth = [r["truth_mean"] for r in runs if r["truth_mean"] is not None]
        rows.append(
            {
                "method": name,
                "runs": len(runs),
                "fitness_mean": float(f.mean()),
                "fitness_std": float(f.std(ddof=1)) if len(f) > 1 else 0.0,
                "fitness_best": float(f.min()),
                "fitness_worst": float(f.max()),
                "validation_mean_mm": float(np.mean(val)) if val else None,
                "validation_truth_mean_mm": float(np.mean(truth)) if truth else None,
                "wall_s_median": float(np.median([r["result"].wall_s for r in runs])),
                "nfev_median": int(np.median([r["result"].nfev for r in runs])),
                "seed_table3": SEED_TABLE3.get(name),
                "fitness_runs": f.tolist(),
            }
        )
    return rows


def pairwise_ranksums(raw: dict) -> list[dict]:
    """Wilcoxon rank-sum test of final eq.-(1) fitness between every pair of methods (two-sided)."""
    out = []
    for a, b in combinations(raw, 2):
        fa = [r["result"].fun for r in raw[a]]
        fb = [r["result"].fun for r in raw[b]]
        stat, p = ranksums(fa, fb)
        out.append({"a": a, "b": b, "statistic": float(stat), "p_value": float(p), "lower": a if np.median(fa) < np.median(fb) else b})
    return out


def _fmt(v, digits=4):
    return "-" if v is None else f"{v:.{digits}g}"


def markdown(rows, tests, title) -> str:
    lines = [f"# {title}", "", "| method | runs | mean eq.(1) mm | std | best | worst | validation mean mm | validation vs truth mm | median wall s | median nfev | seed's Table 3 |", "|" + " --- |" * 11]
    for r in rows:
        lines.append(
            f"| {r['method']} | {r['runs']} | {_fmt(r['fitness_mean'])} | {_fmt(r['fitness_std'])} | {_fmt(r['fitness_best'])} | "
            f"{_fmt(r['fitness_worst'])} | {_fmt(r['validation_mean_mm'])} | {_fmt(r['validation_truth_mean_mm'])} | {_fmt(r['wall_s_median'], 3)} | {r['nfev_median']} | {_fmt(r['seed_table3'])} |"
        )
    lines += ["", "Pairwise Wilcoxon rank-sum tests on final eq.-(1) fitness (two-sided):", "", "| a | b | statistic | p | lower median |", "| --- | --- | --- | --- | --- |"]
    for t in tests:
        lines.append(f"| {t['a']} | {t['b']} | {t['statistic']:.3f} | {t['p_value']:.3g} | {t['lower']} |")
    return "\n".join(lines) + "\n"


def csv_text(rows) -> str:
    buf = io.StringIO()
    keys = [k for k in rows[0] if k != "fitness_runs"]
    writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


@app.command()
def compare(
    methods: Annotated[str, typer.Option(help="Comma-separated method names.")] = DEFAULT_METHODS,
    runs: Annotated[int, typer.Option(help="Seeded runs per method (the seed used 6).")] = 6,
    data: Annotated[Optional[Path], typer.Option(help="Measurement CSV (default: the seed's noise-free Table-2 case).")] = None,
    validate: Annotated[Optional[Path], typer.Option(help="Held-out CSV (default with --data: none).")] = None,
    robot: Annotated[str, typer.Option(help="Preset name or robot TOML file.")] = DEFAULT_ROBOT,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm (default: sidecar, then robot).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the first run; run r uses seed + r.")] = 0,
    out: Annotated[Optional[Path], typer.Option(help="Folder for compare.md / .csv / .json.")] = None,
    rrd: Annotated[Optional[Path], typer.Option(help="Rerun recording: one convergence series per method and run, the table.")] = None,
) -> None:
    """Compare identifiers on the same data: the seed's Table 3, with spread and significance."""
    names = [m.strip() for m in methods.split(",") if m.strip()]
    if not names:
        raise InputError("--methods is empty")
    for name in names:
        get_method(name)
    if runs < 1:
        raise InputError(f"--runs must be at least 1, got {runs}")
    if out is not None and out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    if rrd is not None:
        check_writable(rrd)
    if data is None:
        arm = options.robot_with_tool(robot, tool_offset)
        dataset, validation = seed_case(arm)
        title = "calsim compare: the seed's Table-2 case (20 poses, noise-free)"
    else:
        dataset = read_dataset(data)
        arm = options.robot_for_dataset(robot, tool_offset, dataset, data)
        validation = read_dataset(validate, n_joints=arm.n_joints) if validate is not None else None
        title = f"calsim compare: {data.name}"
    check_dataset(Problem.from_dataset(arm, dataset), dataset)  # before any run or recording
    with recording(rrd, kind="compare") if rrd is not None else nullcontext() as rec:
        on_run = None if rec is None else (lambda name, r, res: log_convergence(rec, f"convergence/{name}/run{r + 1}", res))
        rows, raw = compare_methods(arm, dataset, validation, names, runs, seed, on_run=on_run)
        tests = pairwise_ranksums(raw) if len(names) > 1 and runs > 1 else []
        if rec is not None:
            log_summary(rec, markdown(rows, tests, title))
    console = Console()
    table = Table(title=title)
    for col in ("method", "mean", "std", "best", "worst", "val mean", "val truth", "wall s", "nfev", "seed T3"):
        table.add_column(col, justify="right")
    for r in rows:
        table.add_row(r["method"], _fmt(r["fitness_mean"]), _fmt(r["fitness_std"]), _fmt(r["fitness_best"]), _fmt(r["fitness_worst"]),
                      _fmt(r["validation_mean_mm"]), _fmt(r["validation_truth_mean_mm"]), _fmt(r["wall_s_median"], 3), str(r["nfev_median"]), _fmt(r["seed_table3"]))
    console.print(table)
    console.print(
        "eq.(1) fitness in mm over the identification poses; val mean: mean position error on held-out poses, mm; "
        "val truth: the same against the true positions (simulated data only)."
    )
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        doc = {"title": title, "runs": runs, "methods": rows, "ranksums": tests}
        atomic_write_texts({out / "compare.md": markdown(rows, tests, title), out / "compare.csv": csv_text(rows), out / "compare.json": json.dumps(doc, indent=2) + "\n"})
        console.print(f"wrote {out}/compare.md, compare.csv, compare.json")
