"""``calsim calibrate`` (a dataset from a file) and ``calsim run`` (simulate, identify, validate)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from calsim.files import outputs
from calsim.models.dataset import dataset_inputs, dataset_texts
from calsim.files.exceptions import InputError
from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM
from calsim.models.robot import DEFAULT_ROBOT
from calsim.sim.noise import IsotropicNoise

from . import options
from .app import app
from .defaults import CALIBRATE_METHOD, DEFAULT_BUDGET, DEFAULT_ERROR_SEED, DEFAULT_METHOD, DEFAULT_MODEL, ERROR_SEED_HELP

RUN_FILES = ("measurements.csv", "measurements.json", "validation.csv", "validation.json", "result.json", "calibrated.toml", "run.rrd")


@app.command()
def calibrate(
    data: Annotated[Path, typer.Argument(help="Measurement CSV, columns by name (default q1_deg..qN_deg,x_mm,y_mm,z_mm; see --joint-columns, --point-columns).")],
    out: Annotated[Path, typer.Option("--out", help="Result JSON to write.")] = Path("result.json"),
    robot: Annotated[Optional[str], typer.Option(help="Preset name, robot TOML or URDF file (the nominal model; default: the sidecar's, else kr10-paper).")] = None,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    method: options.CalibrateMethodOpt = None,
    seed: Annotated[int, typer.Option(help="Seed of the identifier.")] = 0,
    validate: Annotated[Optional[Path], typer.Option(help="Held-out measurement CSV for validation.")] = None,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm (default: sidecar, then robot).")] = None,
    rrd: Annotated[Optional[Path], typer.Option(help="Also write a Rerun recording of the calibration.")] = None,
    estimate: Annotated[Optional[str], typer.Option(help="Also identify frames: base (robot base pose in the measurement frame, 6), tool (target offset in the flange, 3), or base,tool.")] = None,
    bound_mm: Annotated[Optional[float], typer.Option(help=f"Search bound on length errors for swarm / global methods, +-mm (default: the model's; dh {SEED_LENGTH_MM}).")] = None,
    bound_rad: Annotated[Optional[float], typer.Option(help=f"Search bound on angle errors for swarm / global methods, +-rad (default: the model's; dh {SEED_ANGLE_RAD}).")] = None,
    model: options.ModelOpt = DEFAULT_MODEL,
    payload_kg: options.PayloadOpt = None,
    mass_scale: options.MassScaleOpt = 1.0,
    compliance_joints: options.ComplianceJointsOpt = None,
    quiet: options.QuietOpt = False,
    export_mjcf: options.MjcfOpt = None,
    export_urdf: options.UrdfOpt = None,
    robust: options.RobustOpt = False,
    tool_frame: options.ToolFrameOpt = "dh",
    units: options.UnitsOpt = "mm",
    budget: options.BudgetOpt = str(DEFAULT_BUDGET),
    joint_columns: options.JointColumnsOpt = None,
    point_columns: options.PointColumnsOpt = None,
    angle_units: options.AngleUnitsOpt = "deg",
    sigma_column: options.SigmaColumnOpt = None,
    orientation_columns: options.OrientationColumnsOpt = None,
    orientation_convention: options.OrientationConventionOpt = "XYZ",
    orientation_units: options.OrientationUnitsOpt = "deg",
    sigma_columns: options.SigmaColumnsOpt = None,
    orientation_noise_deg: options.OrientationNoiseOpt = None,
    temperature_column: options.TemperatureColumnOpt = None,
    fix: options.FixOpt = None,
    free: options.FreeOpt = None,
    targets: Annotated[Optional[str], typer.Option(help="Offsets of the targets of several point groups (--point-columns x1,y1,z1;x2,...), 'x,y,z;x,y,z;...' mm in the flange (--tool-frame), when the sidecar gives none.")] = None,
    noise_mm: Annotated[Optional[float], typer.Option(help="The measurement noise sigma per axis, mm, as you know it (the tracker's), for the misfit test; default: the dataset's sigma column, else its sidecar's noise.")] = None,
    ridge: options.RidgeOpt = None,
    cv: options.CvOpt = "5",
) -> None:
    """Identify the model's parameters (default: the DH errors) from a measurement CSV; write result.json and the calibrated robot beside it."""
    if noise_mm is not None:
        from calsim.optim.misfit import check_stated_sigma  # scipy.special: only when a sigma is stated

        check_stated_sigma(noise_mm)
    options.check_ranges(locals())
    robot = options.robot_choice(robot, tip_link, base_link)
    # numba, scipy (and rerun with --rrd): imported when the command runs, not for --help
    from calsim.optim.frames import parse_estimate
    from calsim.optim.idmodels import get_model
    from calsim.optim.registry import get_method, robust_variant
    from calsim.optim.studies.calibrate_spec import CalibrateSpec, prepare_calibrate

    from .exports import calibrated_path, check_export_formats

    auto, ridge_choice, folds, method = _selection_options(model, ridge, cv, method, robust, default=CALIBRATE_METHOD)
    method = robust_variant(method) if robust else get_method(method).name
    evaluations = options.budget(budget)
    named = None if auto else get_model(model)
    blocks = parse_estimate(estimate)
    columns = options.column_spec(joint_columns, point_columns, units, angle_units, sigma_column, temperature_column)
    if orientation_columns is not None or sigma_columns is not None:  # full-pose rows (models/orientation_columns.py)
        from dataclasses import replace

        from calsim.models.orientation_columns import OrientationColumns

        orientation = OrientationColumns.parse(orientation_columns, orientation_convention, orientation_units, sigma_columns, noise_mm, orientation_noise_deg)
        columns = replace(columns, orientation=orientation)
        if robust or auto or ridge_choice == "auto":  # their folds and discounted rows count points of three coordinates
            raise InputError("full-pose rows (--orientation-columns) work with a named --model, without --robust or --ridge auto, for now")
        if named is not None and "+thermal" in named.name:  # the probe's turn is not scaled by the thermal term
            raise InputError("full-pose rows (--orientation-columns) do not take the +thermal modifier yet; fit the positions alone with it")
    written = [("--out", out), ("calibrated robot", calibrated_path(out)), ("--export-mjcf", export_mjcf), ("--export-urdf", export_urdf), ("--rrd", rrd)]
    outputs.check_outputs(written, dataset_inputs("DATA", data) + dataset_inputs("--validate", validate) + options.robot_inputs(robot))
    if targets is not None and tool_offset is not None:
        raise InputError("give --tool-offset (one target) or --targets (several), not both")
    dataset = options.read_measurements(data, robot, columns, targets, tool_frame)
    arm = options.robot_for_dataset(robot, tool_offset, dataset, data, "dh" if targets is not None else tool_frame)  # --targets took the frame
    outputs.check_outputs(written, options.robot_inputs(arm.source, "robot file"))  # e.g. the sidecar's
    if named is not None:
        check_export_formats(named.name, export_urdf, export_mjcf)  # before any work; --model auto: once chosen
    joints = _joint_list(compliance_joints)
    spec = CalibrateSpec(
        arm, dataset, data, validation=validate, columns=columns, validation_targets_mm=dataset.targets_mm[: dataset.n_targets] if targets else None,
        method=method, seed=seed, budget=evaluations, model="auto" if auto else named.name, ridge=ridge_choice, folds=folds, estimate=blocks,
        fix=fix, free=free, bound_mm=bound_mm, bound_rad=bound_rad, noise_mm=noise_mm, payload_kg=payload_kg, mass_scale=mass_scale,
        compliance_joints=None if joints is None else tuple(joints),
    )
    show = None if quiet else (lambda selection: typer.echo("\n".join(selection.lines())))
    case = prepare_calibrate(spec, on_selection=show, on_model=lambda name: check_export_formats(name, export_urdf, export_mjcf))
    _write_calibration(case, out, rrd=rrd, quiet=quiet, export_mjcf=export_mjcf, export_urdf=export_urdf)


def _write_calibration(case, out: Path, *, rrd, quiet: bool, export_mjcf, export_urdf) -> None:
    """Identify ``case`` (a CalibrateCase) with the progress bar and the recording, write result.json and the robot files at once, print."""
    from .exports import calibrated_path, calibration_files
    from .output import calibrate_and_record, held_out_figures, print_summary, print_verdict, write_json

    arm, dataset = case.spec.robot, case.identification
    recorded: dict = {}  # the recording, written with result.json (all or nothing)
    cal = calibrate_and_record(arm, dataset, show_progress=not quiet, rrd=rrd, title=case.title, notes=case.notes, pending=recorded, **case.calibrate_options())
    record, files = calibration_files(cal, toml=calibrated_path(out), mjcf=export_mjcf, urdf=export_urdf)
    write_json(out, record, {**files, **recorded})
    if not quiet:
        print_summary(arm, dataset, record, case.validation, case.title, problem=cal.problem)
    print_verdict(record)
    figures = held_out_figures(record) if quiet else ""  # --quiet: the figures the user ran it for, on the closing line
    typer.echo(figures + f"wrote {', '.join(str(p) for p in (out, *files))}" + (f" and {rrd}; open it with: calsim view {rrd}" if rrd else ""))


def _selection_options(model: str, ridge: str | None, cv: str, method: str | None, robust: bool, *, default: str = DEFAULT_METHOD):
    """(auto, ridge choice, folds, method) of --model / --ridge / --cv / --method; the least-squares rule checked.

    ``default``: the command's method when --method is left out (calibrate: lm, run: the paper's
    pso-aco). --model auto and a ridge fit by least squares: the method defaults to lm there and must be lm.
    """
    from calsim.optim.model_selection import parse_folds, parse_ridge

    auto = str(model).strip().lower() == "auto"
    choice = parse_ridge(ridge)
    if auto and ridge is None:
        choice = "auto"
    folds = parse_folds(cv)
    least_squares = auto or choice not in (None, 0.0)
    if method is None:
        method = "lm" if least_squares else default
    if least_squares and (method.strip().lower() != "lm" or robust):
        what = "--model auto" if auto else "--ridge"
        raise InputError(f"{what} fits by least squares: use --method lm (or leave --method out), without --robust")
    return auto, choice, folds, method


def _joint_list(text: str | None) -> list[int] | None:
    """'2,3,5' -> [2, 3, 5] (1-based joints); None -> None (all)."""
    if text is None:
        return None
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"--compliance-joints must be comma-separated joint numbers such as 2,3,5, got {text!r}") from None


@app.command()
def run(
    out: Annotated[Optional[Path], typer.Option("--out", help="Run folder (default runs/<timestamp>).")] = None,
    robot: Annotated[str, typer.Option(help="Preset name, robot TOML or URDF file (with --tip-link).")] = DEFAULT_ROBOT,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    errors: Annotated[str, typer.Option(help="Error set: table2, zero, random or realistic (docs/world.md).")] = "table2",
    poses: Annotated[int, typer.Option(help="Identification poses.")] = 20,
    validation_poses: Annotated[int, typer.Option(help="Held-out validation poses.")] = 200,
    noise_mm: Annotated[Optional[float], typer.Option(help=options.NOISE_HELP + " 0 is the seed's case.")] = None,
    method: options.RunMethodOpt = None,
    seed: Annotated[int, typer.Option(help="Seed: poses and noise use it, validation seed + 1.")] = 0,
    error_seed: Annotated[int, typer.Option(help=ERROR_SEED_HELP)] = DEFAULT_ERROR_SEED,
    error_length_mm: Annotated[Optional[float], typer.Option(help="Random error set: length bound, mm (default 0.25).")] = None,
    error_angle_rad: Annotated[Optional[float], typer.Option(help="Random error set: angle bound, rad (default 0.05).")] = None,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm.")] = None,
    record: Annotated[bool, typer.Option(help="Write the Rerun recording DIR/run.rrd.")] = True,
    quiet: options.QuietOpt = False,
    export_mjcf: options.MjcfOpt = None,
    export_urdf: options.UrdfOpt = None,
    robust: options.RobustOpt = False,
    outliers: Annotated[Optional[str], typer.Option(help="Gross errors on a fraction of the identification poses, FRACTION[:SIZE_MM] (default 2-5 mm); the held-out set stays clean.")] = None,
    tool_frame: options.ToolFrameOpt = "dh",
    targets: Annotated[Optional[str], typer.Option(help="Measure several targets per pose, 'x,y,z;x,y,z;...' mm in the flange (--tool-frame), in both the identification and the held-out set.")] = None,
    budget: options.BudgetOpt = str(DEFAULT_BUDGET),
    model: options.ModelOpt = DEFAULT_MODEL,
    payload_kg: options.PayloadOpt = None,
    mass_scale: options.MassScaleOpt = 1.0,
    compliance_joints: options.ComplianceJointsOpt = None,
    fix: options.FixOpt = None,
    free: options.FreeOpt = None,
    gear_error: Annotated[Optional[str], typer.Option(help=options.GEAR_HELP + " Both the identification and the held-out set.")] = None,
    ridge: options.RidgeOpt = None,
    cv: options.CvOpt = "5",
) -> None:
    """One calibration end to end: simulate the seed's case, identify, validate, write DIR/."""
    execute_run(
        out or Path("runs") / time.strftime("%Y%m%d-%H%M%S"), record=record, quiet=quiet, export_mjcf=export_mjcf, export_urdf=export_urdf,
        robot=options.robot_choice(robot, tip_link, base_link), errors=errors, poses=poses, validation_poses=validation_poses, noise_mm=noise_mm,
        method=method, seed=seed, error_seed=error_seed, error_length_mm=error_length_mm, error_angle_rad=error_angle_rad, tool_offset=tool_offset,
        robust=robust, outliers=outliers, tool_frame=tool_frame, targets=targets, budget=options.budget(budget), model=model, payload_kg=payload_kg,
        mass_scale=mass_scale, compliance_joints=compliance_joints, fix=fix, free=free, gear_error=gear_error, ridge=ridge, cv=cv,
    )


def execute_run(
    folder: Path, *, record=True, quiet=False, echo=True, export_mjcf=None, export_urdf=None,
    robot=DEFAULT_ROBOT, errors="table2", poses=20, validation_poses=200, noise_mm=None, method=None, seed=0,
    error_seed=DEFAULT_ERROR_SEED, error_length_mm=None, error_angle_rad=None, tool_offset=None, robust=False, outliers=None,
    tool_frame="dh", targets=None, budget=DEFAULT_BUDGET, model=DEFAULT_MODEL, payload_kg=None, mass_scale=1.0,
    compliance_joints=None, fix=None, free=None, gear_error=None, ridge=None, cv="5",
) -> dict:
    """The body of ``calsim run``: parse the options into a RunSpec, check the outputs, run it (optim/studies/run.py), write DIR/.

    The first five keywords are about files and the console; the rest are the command's options
    as text (``budget`` already parsed). Returns the result.json content."""
    options.check_ranges({"poses": poses, "validation_poses": validation_poses, "noise_mm": noise_mm, "seed": seed, "error_seed": error_seed,
                          "payload_kg": payload_kg, "mass_scale": mass_scale})
    from calsim.optim.idmodels import get_model
    from calsim.optim.registry import get_method, robust_variant
    from calsim.optim.studies.run import RunSpec, prepare_run

    from .exports import check_export_formats

    auto, ridge_choice, folds, method = _selection_options(model, ridge, cv, method, robust)
    method = robust_variant(method) if robust else get_method(method).name
    named = None if auto else get_model(model)
    joints = _joint_list(compliance_joints)
    gross = options.parse_outliers(outliers)
    outputs.check_folder_creatable(folder, "run folder")  # names first: a folder name too long for the file system
    _check_run_folder(folder)
    own = [(name, folder / name, True) for name in RUN_FILES]
    exports = [(label, p, Path(p).parent == folder) for label, p in (("--export-mjcf", export_mjcf), ("--export-urdf", export_urdf)) if p is not None]
    outputs.check_outputs(own + exports, options.robot_inputs(robot))
    if targets is not None and tool_offset is not None:
        raise InputError("give --tool-offset (one target) or --targets (several), not both")
    if named is not None:
        check_export_formats(named.name, export_urdf, export_mjcf)
    arm = options.robot_with_tool(robot, tool_offset, "dh" if targets is not None else tool_frame)
    spec = RunSpec(
        options.error_world(errors, arm, error_seed, error_length_mm, error_angle_rad), options.noise_model(None, noise_mm), errors=errors,
        poses=poses, validation_poses=validation_poses, seed=seed, method=method, budget=budget, model="auto" if auto else named.name,
        payload_kg=payload_kg, mass_scale=mass_scale, compliance_joints=None if joints is None else tuple(joints), fix=fix, free=free,
        ridge=ridge_choice, folds=folds, outliers=gross, targets_mm=options.parse_targets(targets, arm, tool_frame) if targets is not None else None,
        effects=options.gear_effects(gear_error, arm.n_joints),
    )
    show = (lambda selection: typer.echo("\n".join(selection.lines()))) if echo and not quiet else None
    case = prepare_run(spec, on_selection=show, on_model=lambda name: check_export_formats(name, export_urdf, export_mjcf))  # --model auto: once chosen
    created = not folder.exists()
    outputs.make_folder(folder, "run folder")
    with outputs.folder_lock(folder, "run folder"):
        _check_run_folder(folder)  # again, now that no other run can start in it
        try:
            return _write_run(folder, case, record=record, quiet=quiet, echo=echo, export_mjcf=export_mjcf, export_urdf=export_urdf)
        except BaseException:  # only now is everything in the folder this run's
            _remove_failed_run(folder, created)
            raise


def _remove_failed_run(folder: Path, created: bool) -> None:
    """A run that failed or was interrupted leaves its folder as it found it (README, "Guarantees").

    Its files are written in one all-or-nothing step (``_write_run``), so there is at most a
    half-renamed set to remove; the folder was empty when the lock was taken, so every run file
    in it is this run's. A folder the run created is removed when empty.
    """
    for name in RUN_FILES:
        try:
            (folder / name).unlink()
        except FileNotFoundError:
            pass
        except OSError:
            continue
    if created:
        try:
            folder.rmdir()
        except OSError:
            pass


def _check_run_folder(folder: Path) -> None:
    """A run folder must be new or empty; partial files of killed writers do not count (they are removed)."""
    if not folder.is_dir():
        return
    outputs.remove_stale_partials(folder)
    if any(folder.iterdir()):
        raise InputError(f"run folder {folder} exists and is not empty")


def _write_run(folder: Path, case, *, record: bool, quiet: bool, echo: bool, export_mjcf, export_urdf) -> dict:
    """Identify ``case`` (a RunCase) with the progress bar and the recording, write every file of the run at once, print."""
    from .exports import calibration_files
    from calsim.optim.studies.run import least_squares_comparison

    from .output import calibrate_and_record, held_out_figures, print_summary, print_verdict, write_json

    spec, model, ident, held_out = case.spec, case.model, case.identification, case.validation
    arm, noise_text = spec.robot, f"noise: {_describe_noise(spec.noise)}"
    say = typer.echo if echo else (lambda *_: None)
    each = "" if spec.targets_mm is None else f" x {len(spec.targets_mm)} targets"
    named = "" if model.name == DEFAULT_MODEL else f", model {model.name}"
    say(f"calsim run: {arm.name}, errors {spec.errors}, {spec.poses} poses + {spec.validation_poses} held out{each}, {noise_text}, "
        f"method {spec.method}{named}, seed {spec.seed}")
    data_files = {**dataset_texts(folder / "measurements.csv", ident), **dataset_texts(folder / "validation.csv", held_out)}
    rrd = folder / "run.rrd" if record else None
    recorded: dict = {}
    title = f"calsim run: {arm.name}, errors {spec.errors}, {noise_text}{named}"
    cal = calibrate_and_record(arm, ident, show_progress=not quiet, rrd=rrd, title=title, pending=recorded, **case.calibrate_options())
    written, files = calibration_files(cal, toml=folder / "calibrated.toml", mjcf=export_mjcf, urdf=export_urdf)
    write_json(folder / "result.json", written, {**data_files, **files, **recorded})  # every file of the run, all or nothing
    if echo:
        if not quiet:
            print_summary(arm, ident, written, held_out, f"calsim run ({noise_text}{named})", problem=cal.problem)
        print_verdict(written)
        comparison = least_squares_comparison(case, cal)  # a swarm's answer beside LM's and the noise floor
        if comparison:
            say(comparison)
        robot_file = ", calibrated.toml" if files else ""
        say((held_out_figures(written) if quiet else "") + f"wrote {folder}/result.json{robot_file}, measurements.csv (+ .json), validation.csv (+ .json)" + (", run.rrd" if record else "")
            + "".join(f", {p}" for p in (export_mjcf, export_urdf) if p is not None)
            + ("" if files else f"; the calibrated {model.name} model is in result.json (no robot file: a target plate has no single tool)"))
        if record:
            say(f"open the recording with: calsim view {rrd}")
    return written.to_json()


def _describe_noise(noise) -> str:
    if isinstance(noise, IsotropicNoise):
        return "none" if noise.sigma_mm == 0 else f"isotropic sigma {noise.sigma_mm} mm"
    return "laser-tracker model (AT9xx-class, range dependent)"
