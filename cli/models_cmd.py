"""``calsim models`` (the identification models; ``--select DATA`` ranks them on data) and ``calsim methods``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from calsim.files.exceptions import InputError
from calsim.models.columns import column_warnings
from calsim.models.robot import DEFAULT_ROBOT

from . import options
from .app import app
from .defaults import DEFAULT_MODEL


@app.command("models")
def models_cmd(
    robot: Annotated[Optional[str], typer.Option(help="Robot whose parameter counts are shown (with --select: default the sidecar's).")] = None,
    select: Annotated[Optional[Path], typer.Option("--select", help="Rank the models on this measurement CSV by cross-validation (writes nothing).")] = None,
    ridge: Annotated[Optional[str], typer.Option(help="--select: the ridge of the ranked fits: auto (default: chosen by cross-validation), none, or lambda >= 0.")] = None,
    cv: Annotated[str, typer.Option("--cv", help="--select: a number of folds (>= 2) or loo (leave-one-out).")] = "5",
    noise_mm: Annotated[Optional[float], typer.Option(help="--select: the measurement sigma per axis, mm, for the misfit column (default: sigma column, else sidecar).")] = None,
    seed: Annotated[int, typer.Option(help="--select: seed of the fold assignment.")] = 0,
    units: options.UnitsOpt = "mm",
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    joint_columns: options.JointColumnsOpt = None,
    point_columns: options.PointColumnsOpt = None,
    angle_units: options.AngleUnitsOpt = "deg",
    sigma_column: options.SigmaColumnOpt = None,
    estimate: Annotated[Optional[str], typer.Option(help="--select: frame blocks fitted with every model, e.g. base,tool (never regularised).")] = None,
    fix: options.FixOpt = None,
    free: options.FreeOpt = None,
    payload_kg: options.PayloadOpt = None,
    mass_scale: options.MassScaleOpt = 1.0,
    compliance_joints: options.ComplianceJointsOpt = None,
) -> None:
    """List the identification models (combine a geometric one with +compliance); --select DATA ranks them on data."""
    from calsim.optim.idmodels import MODELS, MODIFIERS, get_model

    if select is not None:
        columns = options.column_spec(joint_columns, point_columns, units, angle_units, sigma_column)
        effects = {"payload_kg": payload_kg, "mass_scale": mass_scale, "compliance_joints": compliance_joints}
        _select_models(select, options.robot_choice(robot, tip_link, base_link), ridge, cv, noise_mm, seed, columns, estimate, fix, free, effects)
        return
    if payload_kg is not None or mass_scale != 1.0 or compliance_joints is not None:
        raise InputError("--payload-kg, --mass-scale and --compliance-joints configure the +compliance models of --select DATA; give --select")
    arm = options.robot_with_tool(robot or DEFAULT_ROBOT, None)
    for entry in MODELS.values():
        try:
            count = str(entry.build(arm).n_params)
        except InputError:
            count = "-"  # does not apply to this robot (e.g. dh-hayati without parallel axes)
        typer.echo(f"{entry.name:16s} {count:>4s}  {entry.summary}")
    for name, summary in MODIFIERS.items():
        extra = get_model(f"{DEFAULT_MODEL}+{name}").build(arm).n_params - arm.n_params if arm.has_masses or name != "compliance" else arm.n_joints
        typer.echo(f"{'+' + name:16s} {'+' + str(extra):>4s}  {summary}")


def _select_models(data: Path, robot, ridge, cv, noise_mm, seed, columns, estimate, fix, free, effects: dict) -> None:
    """``calsim models --select DATA``: the --model auto table, nothing fitted beyond it, nothing written.

    ``ridge``: the --ridge text, applied as ``calibrate --model auto`` applies it (None: auto);
    ``effects``: --payload-kg / --mass-scale / --compliance-joints, as ``calibrate`` builds the
    +compliance models with them (optim/studies/run.py ``compliance_options``).
    """
    if noise_mm is not None:
        from calsim.optim.misfit import check_stated_sigma

        check_stated_sigma(noise_mm)
    options.check_ranges({"seed": seed, "payload_kg": effects["payload_kg"], "mass_scale": effects["mass_scale"]})
    from calsim.optim.studies.run import compliance_options

    from .calibrate_cmd import _joint_list

    joints = _joint_list(effects["compliance_joints"])
    model_options = compliance_options(effects["payload_kg"], effects["mass_scale"], None if joints is None else tuple(joints))
    from calsim.optim.misfit import noise_statement
    from calsim.optim.model_selection import parse_folds, parse_ridge, select as select_models

    choice = parse_ridge(ridge)
    folds = parse_folds(cv)
    from calsim.optim.frames import parse_estimate

    blocks = parse_estimate(estimate)
    dataset = options.read_measurements(data, robot, columns)
    arm = options.robot_for_dataset(robot, None, dataset, data)
    for note in column_warnings((data, dataset)):
        typer.echo(f"calsim: warning: {note}", err=True)
    statement, _ = noise_statement(dataset, noise_mm)
    selection = select_models(arm, dataset, folds=folds, ridge="auto" if ridge is None else choice, seed=seed, noise=statement,
                              estimate=blocks, fix=fix, free=free, model_options=model_options)
    typer.echo("\n".join(selection.lines()))
    typer.echo(f"best: --model {selection.winner}" + (f" --ridge {selection.ridge:g}" if selection.ridge else "") + f" (cross-validation {selection.wall_s:.2f} s)")


@app.command()
def methods() -> None:
    """List the registered identification methods."""
    from calsim.optim.registry import METHODS

    for m in METHODS.values():
        typer.echo(f"{m.name:16s} {m.family:8s} {m.summary}")
