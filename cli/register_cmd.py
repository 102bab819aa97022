"""``calsim register``: a calibration re-registered on a new session (tracker moved, probe remounted), the arm kept."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from calsim.files import outputs
from calsim.models.dataset import dataset_inputs

from . import options
from .app import app


@app.command()
def register(
    data: Annotated[Path, typer.Argument(help="Measurement CSV of the new session, columns by name as for calibrate (a few poses are enough).")],
    calibration: Annotated[Path, typer.Option("--calibration", help="result.json of calsim calibrate / run / register (any model), or its calibrated.toml.")],
    out: Annotated[Path, typer.Option("--out", help="Result JSON to write (the calibrated robot TOML is written beside it).")] = Path("result.json"),
    robot: Annotated[Optional[str], typer.Option(help="The nominal robot (default: the calibration's); must be the one it was identified on.")] = None,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    estimate: Annotated[Optional[str], typer.Option(help="What moved: base (the robot base in the tracker frame, 6), tool (the measured point on the flange, 3), or base,tool (default).")] = None,
    validate: Annotated[Optional[Path], typer.Option(help="Held-out measurement CSV of the same session, scored after the registration.")] = None,
    noise_mm: Annotated[Optional[float], typer.Option(help="The measurement noise sigma per axis, mm, for the misfit test; default: the data's sigma column, else its sidecar's.")] = None,
    units: options.UnitsOpt = "mm",
    joint_columns: options.JointColumnsOpt = None,
    point_columns: options.PointColumnsOpt = None,
    angle_units: options.AngleUnitsOpt = "deg",
    sigma_column: options.SigmaColumnOpt = None,
    quiet: options.QuietOpt = False,
) -> None:
    """Estimate only the base and / or tool of a calibrated arm from a new session's poses; write result.json and the robot beside it."""
    if noise_mm is not None:
        from calsim.optim.misfit import check_stated_sigma

        check_stated_sigma(noise_mm)
    robot = options.robot_choice(robot, tip_link, base_link)
    from calsim.optim.registration import parse_register_estimate

    blocks = parse_register_estimate(estimate)
    columns = options.column_spec(joint_columns, point_columns, units, angle_units, sigma_column)
    from .exports import calibrated_path

    written = [("--out", out), ("calibrated robot", calibrated_path(out))]
    inputs = dataset_inputs("DATA", data) + dataset_inputs("--validate", validate) + [("--calibration", calibration)] + options.robot_inputs(robot)
    outputs.check_outputs(written, inputs)
    arm, dataset, held_out = _read_inputs(data, calibration, robot, columns, validate)
    outputs.check_outputs(written, options.robot_inputs(arm.nominal.source, "robot file"))
    _register_and_write(arm, dataset, held_out, data=data, calibration=calibration, out=out, blocks=blocks, noise_mm=noise_mm, quiet=quiet, validate=validate)


def _read_inputs(data: Path, calibration: Path, robot: str | None, columns, validate: Path | None):
    """(calibrated arm, new session, held-out set or None): the robot of the data checked against the calibration's."""
    from calsim.models.calibration_files import read_calibration
    from calsim.models.campaign_arm import check_same_campaign_arm
    from calsim.models.dataset import read_dataset, read_sidecar

    meta = read_sidecar(data)
    if "robot" in meta and not isinstance(meta["robot"], str):
        from calsim.files.exceptions import InputError

        raise InputError(f"{data}: its sidecar's robot must be a preset name or a path")
    # --robot, else the sidecar's (a --robot that disagrees with the sidecar is refused), else the calibration's
    named = options.dataset_robot(robot, meta, data) if robot is not None or meta.get("robot") else None
    arm = read_calibration(calibration, named)  # another robot or chain than the calibration's: refused (models/calibration_files.py)
    dataset = read_dataset(data, robot=arm.nominal, columns=columns)
    held_out = None
    if validate is not None:
        held_out = read_dataset(validate, robot=arm.nominal, columns=columns)
        check_same_campaign_arm(arm.nominal, dataset, data, held_out, validate)
    return arm, dataset, held_out


def _register_and_write(arm, dataset, held_out, *, data: Path, calibration: Path, out: Path, blocks, noise_mm, quiet: bool, validate=None) -> None:
    from dataclasses import replace

    from calsim.models.calibrated import arm_toml
    from calsim.models.columns import column_warnings
    from calsim.optim.records import json_safe
    from calsim.optim.registration import register
    from calsim.optim.studies.run import robot_entries

    from .exports import calibrated_path
    from .output import held_out_figures, print_verdict, write_json

    for note in column_warnings((data, dataset), (validate, held_out)):
        typer.echo(note, err=True)
    entries = {"dataset": str(data), **robot_entries(arm.nominal),
               "registration": {"calibration": str(calibration), "estimate": list(blocks), "arm_model": arm.model, "arm_name": arm.name}}
    reg = register(arm, dataset, estimate=blocks, validation=held_out, noise_mm=noise_mm, extra=entries)
    record = replace(reg.calibration.record, calibrated_arm=json_safe(reg.arm.describe()))
    notes = (f"Registered with calsim register on {data.name} (estimated: {', '.join(blocks)}); the arm is that of {calibration.name}.",)
    toml = calibrated_path(out)
    write_json(out, record, {toml: arm_toml(reg.arm, notes)})
    if not quiet:
        for line in summary_lines(reg, data, held_out):
            typer.echo(line)
    print_verdict(record)
    typer.echo((held_out_figures(record) if quiet else "") + f"wrote {out}, {toml}")


def summary_lines(reg, data: Path, held_out) -> list[str]:
    """What the registration found: the frames, the fit and the held-out error (mm)."""
    import numpy as np

    rec, arm = reg.calibration.record, reg.arm
    lines = [f"calsim register: {arm.model} arm of {arm.nominal.name} kept; estimated {', '.join(reg.estimate)} from {rec.n_poses} poses of {data.name}"]
    if "base" in reg.estimate:
        base = rec.frames["base"]
        lines.append("  base in the tracker frame: translation " + ", ".join(f"{v:.3f}" for v in base["translation_mm"])
                     + " mm, rpy " + ", ".join(f"{v:.4f}" for v in base["rpy_deg"]) + " deg")
    if "tool" in reg.estimate:
        lines.append("  tool (DH frame J): " + ", ".join(f"{v:.3f}" for v in np.asarray(arm.nominal.tool)) + " mm")
    lines.append(f"  fit: rms {rec.rms_mm:.4f} mm, max {rec.max_mm:.4f} mm")
    if held_out is not None and rec.validation is not None:
        v = rec.validation
        lines.append(f"  held out ({held_out.n} poses): rms {v.rms_mm:.4f} mm, mean {v.mean_mm:.4f} mm, max {v.max_mm:.4f} mm")
    return lines
