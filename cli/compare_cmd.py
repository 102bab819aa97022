"""``calsim compare``: the seed's Table 3 on one dataset, every method over repeated seeded runs."""

from __future__ import annotations

import json
import math
import sys
from contextlib import nullcontext
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from calsim.files import outputs
from calsim.models.dataset import dataset_inputs, read_dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import DEFAULT_ROBOT

from . import options
from .app import app
from calsim.models.campaign_arm import check_same_campaign_arm
from calsim.models.columns import column_warnings
from .defaults import DEFAULT_BUDGET, QUIET_HELP
from .tables import emit

DEFAULT_METHODS = "pso,wpso,bpso,pso-aco,lm"


@app.command()
def compare(
    methods: Annotated[str, typer.Option(help="Comma-separated method names.")] = DEFAULT_METHODS,
    runs: Annotated[int, typer.Option(help="Seeded runs per method (the seed used 6).")] = 6,
    data: Annotated[Optional[Path], typer.Option(help="Measurement CSV (default: the seed's noise-free Table-2 case).")] = None,
    validate: Annotated[Optional[Path], typer.Option(help="Held-out CSV (default with --data: none).")] = None,
    robot: Annotated[Optional[str], typer.Option(help="Preset name, robot TOML or URDF file (with --tip-link; default: the sidecar's, else kr10-paper).")] = None,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm (default: sidecar, then robot).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the first run; run r uses seed + r.")] = 0,
    out: Annotated[Optional[Path], typer.Option(help="Folder for compare.md / .csv / .json.")] = None,
    rrd: Annotated[Optional[Path], typer.Option(help="Rerun recording: one convergence series per method and run, the table.")] = None,
    quiet: Annotated[bool, typer.Option(help=QUIET_HELP)] = False,
    budget: Annotated[str, typer.Option(help="Fitness evaluations per run for every global method (default 40000 = the seed's 200 x 200), or 'paper': each method's configured iterations.")] = str(DEFAULT_BUDGET),
    joint_columns: options.JointColumnsOpt = None,
    point_columns: options.PointColumnsOpt = None,
    units: options.UnitsOpt = "mm",
    angle_units: options.AngleUnitsOpt = "deg",
    sigma_column: options.SigmaColumnOpt = None,
    tool_frame: options.ToolFrameOpt = "dh",
    estimate: Annotated[Optional[str], typer.Option(help="Also identify frames, as calsim calibrate: base (the measurement frame, 6), tool (the target in the flange, 3), or base,tool.")] = None,
    fix: options.FixOpt = None,
    free: options.FreeOpt = None,
    bound_mm: Annotated[Optional[float], typer.Option(help="Search bound on length errors of the global methods, +-mm (default: the seed's 0.25).")] = None,
    bound_rad: Annotated[Optional[float], typer.Option(help="Search bound on angle errors of the global methods, +-rad (default: the seed's 0.05).")] = None,
) -> None:
    """Compare identifiers on the same data: the seed's Table 3, with spread and significance."""
    # the engine (numba, scipy, MuJoCo) and rerun: imported when the command runs, not for --help
    from calsim.optim.calibration import prepare
    from calsim.optim.frames import parse_estimate
    from calsim.optim.idmodels import get_model
    from calsim.optim.studies.calibrate_spec import model_bounds
    from calsim.optim.registry import check_method_budget, get_method
    from calsim.optim.studies.compare import MILESTONES_MM, budget_text, compare as compare_all, fmt, milestone_text, seed_case

    from .output import progress_bar
    from .recording import compare_blueprint, log_convergence, log_summary, recording

    names = [m.strip() for m in methods.split(",") if m.strip()]
    if not names:
        raise InputError("--methods is empty")
    for name in names:
        get_method(name)
    options.check_ranges({"runs": runs, "seed": seed})
    robot = options.robot_choice(robot, tip_link, base_link)
    blocks = parse_estimate(estimate)
    for value, flag in ((bound_mm, "--bound-mm"), (bound_rad, "--bound-rad")):  # before the data are read
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InputError(f"{flag} must be finite and positive, got {value}")
    evaluations = options.budget(budget)
    columns = options.column_spec(joint_columns, point_columns, units, angle_units, sigma_column)
    if out is not None and out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    written = [] if out is None else [(f"--out {out}:", out / name, True) for name in ("compare.md", "compare.csv", "compare.json")]
    outputs.check_outputs([("--rrd", rrd), *written], dataset_inputs("--data", data) + dataset_inputs("--validate", validate) + options.robot_inputs(robot))
    if data is None:
        arm = options.robot_with_tool(robot or DEFAULT_ROBOT, tool_offset, tool_frame)
        dataset, validation = seed_case(arm)
        title = "calsim compare: the seed's Table-2 case (20 poses, noise-free)"
    else:
        dataset = options.read_measurements(data, robot, columns)
        arm = options.robot_for_dataset(robot, tool_offset, dataset, data, tool_frame)
        outputs.check_outputs([("--rrd", rrd)], options.robot_inputs(arm.source, "robot file"))  # e.g. the sidecar's
        validation = read_dataset(validate, robot=arm, columns=columns) if validate is not None else None  # the same mapping
        if validation is not None:
            check_same_campaign_arm(arm, dataset, data, validation, validate)
        for note in column_warnings((data, dataset), (validate, validation)):
            typer.echo(f"calsim: warning: {note}", err=True)
        title = f"calsim compare: {data.name}"
    bounds = None
    if bound_mm is not None or bound_rad is not None:
        bounds = model_bounds(get_model("dh").build(arm, meta=dataset.meta), bound_mm, bound_rad)
    setup = dict(estimate=blocks, fix=fix, free=free, bounds=bounds)  # the problem every method gets (calsim calibrate's options)
    problem, _, _ = prepare(arm, dataset, **setup)  # check the data before any run or recording
    for name in names:
        check_method_budget(name, evaluations, problem.n_free)
    recorded: dict = {}  # the recording, written with the --out files (all or nothing)
    with recording(rrd, kind="compare", pending=recorded) if rrd is not None else nullcontext() as rec:
        on_run = None if rec is None else (lambda name, r, res: log_convergence(rec, f"convergence/{name}/run{r + 1}", res))
        with progress_bar(not quiet and sys.stderr.isatty()) as bar:

            def progress(name: str, r: int):
                total = get_method(name).identifier.planned_iterations(evaluations, problem.n_free)
                task = bar.add_task(f"{name} run {r + 1}/{runs}", total=total, best=float("nan"))
                return lambda i, best: bar.update(task, completed=i, best=best)

            comparison = compare_all(arm, dataset, methods=names, runs=runs, seed=seed, validation=validation, progress=progress, on_run=on_run, budget=evaluations, **setup)
        if rec is not None:
            log_summary(rec, comparison.markdown(title))
            rec.send_blueprint(compare_blueprint(names, runs))  # exact entity paths, now that the runs exist
    console = Console()
    table = Table(title=title)
    columns = ["method", "mean mm", "std mm", "best mm", "worst mm", "val mean mm", "val truth mm", "wall s", "nfev", "max nfev"]
    for col in columns + [f"to {level:g} mm" for level in MILESTONES_MM] + ["seed T3 mm"]:
        table.add_column(col, justify="right")
    for r in comparison.rows:
        table.add_row(r.method, fmt(r.fitness_mean), fmt(r.fitness_std), fmt(r.fitness_best), fmt(r.fitness_worst),
                      fmt(r.validation_mean_mm), fmt(r.validation_truth_mean_mm), fmt(r.wall_s_median, 3), str(r.nfev_median),
                      str(r.nfev_max), *(milestone_text(r, level) for level in MILESTONES_MM), fmt(r.seed_table3))
    if not quiet:
        emit(table, console)
        console.print(
            f"budget: {budget_text(evaluations)}; nfev: median and max evaluations used. "
            "eq.(1) fitness in mm over the identification poses; val mean: mean position error on held-out poses, mm; "
            "val truth: the same against the true positions (simulated data only); to L mm: median evaluations until the "
            "best eq.(1) first reached L mm (runs that did / runs).", soft_wrap=True,
        )
    written = []
    if out is not None:
        outputs.make_folder(out, "--out folder")
        doc = comparison.record(title).to_json()
        outputs.write_files({out / "compare.md": comparison.markdown(title), out / "compare.csv": comparison.csv(), out / "compare.json": json.dumps(doc, indent=2) + "\n", **recorded})
        written.append(f"{out}/compare.md, compare.csv, compare.json")
    elif recorded:
        outputs.write_files(recorded)
    if rrd is not None:
        written.append(f"{rrd}; open it with: calsim view {rrd}")
    if written:
        console.print("wrote " + " and ".join(written), markup=False, highlight=False, soft_wrap=True)
