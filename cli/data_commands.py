"""Commands about robots and data: ``robots``, ``simulate``, ``export-mjcf``."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from calsim.files import outputs
from calsim.models.dataset import dataset_inputs, dataset_outputs, write_dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import DEFAULT_ROBOT, load_robot, preset_names

from . import options
from .options import ToolFrameOpt
from .app import app
from .defaults import DEFAULT_ERROR_SEED, DEFAULT_MARGIN_DEG, ERROR_SEED_HELP
from .tables import emit
from calsim.models.pose_files import read_poses

RobotOpt = Annotated[str, typer.Option("--robot", help="Preset name, robot TOML file, or URDF file (with --tip-link).")]
ToolOpt = Annotated[Optional[str], typer.Option(help="Target in the flange frame, 'x,y,z' mm (default: robot file).")]
ErrorsOpt = Annotated[str, typer.Option("--errors", help="Error set: table2, zero, random or realistic (docs/world.md).")]
ErrorSeedOpt = Annotated[int, typer.Option(help=ERROR_SEED_HELP)]
LengthOpt = Annotated[Optional[float], typer.Option(help="Random error set: length bound, mm (default 0.25).")]
OutliersOpt = Annotated[Optional[str], typer.Option(help="Gross errors on a fraction of the poses, FRACTION[:SIZE_MM] (size a length or LOW-HIGH, default 2-5 mm), e.g. 0.05.")]
AngleOpt = Annotated[Optional[float], typer.Option(help="Random error set: angle bound, rad (default 0.05).")]


@app.command()
def robots(
    urdf: Annotated[Optional[Path], typer.Option("--urdf", help="Print the chain of this URDF file (with --tip-link) and the DH description derived from it.")] = None,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
) -> None:
    """List the robot presets with their DH tables, or the chain of a URDF robot (--urdf FILE --tip-link NAME)."""
    console = Console()
    if urdf is not None:
        from calsim.models.urdf_chain import describe_chain

        typer.echo(describe_chain(urdf, tip_link, base_link))
        return
    if tip_link or base_link:
        raise InputError("--tip-link / --base-link go with --urdf FILE")
    for name in preset_names():
        robot = load_robot(name)
        table = Table(title=f"{name}  (tool offset {list(robot.tool_offset_mm)} mm)")
        for col in ("joint", "a mm", "alpha deg", "d mm", "theta_off deg", "sign", "range deg"):
            table.add_column(col, justify="right")
        for i, j in enumerate(robot.joints):
            table.add_row(
                str(i + 1),
                f"{j.a_mm:g}",
                f"{math.degrees(j.alpha_rad):g}",
                f"{j.d_mm:g}",
                f"{math.degrees(j.theta_offset_rad):g}",
                f"{j.sign:+d}",
                f"{math.degrees(j.min_rad):g} .. {math.degrees(j.max_rad):g}",
            )
        emit(table, console)


@app.command()
def simulate(
    out: Annotated[Path, typer.Option("--out", help="Measurement CSV to write (sidecar JSON beside it).")],
    robot: RobotOpt = DEFAULT_ROBOT,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    errors: ErrorsOpt = "table2",
    poses: Annotated[int, typer.Option(help="Number of poses to measure.")] = 20,
    noise_mm: Annotated[Optional[float], typer.Option(help=options.NOISE_HELP)] = None,
    noise_model: Annotated[Optional[str], typer.Option(help="isotropic (with --noise-mm) or tracker (range-dependent; the default without --noise-mm).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of poses and noise.")] = 0,
    error_seed: ErrorSeedOpt = DEFAULT_ERROR_SEED,
    error_length_mm: LengthOpt = None,
    error_angle_rad: AngleOpt = None,
    tool_offset: ToolOpt = None,
    tracker_pos: Annotated[Optional[str], typer.Option(help="Tracker position in the base frame, 'x,y,z' mm.")] = None,
    margin_deg: Annotated[float, typer.Option(help="Keep sampled joints this far inside their limits.")] = DEFAULT_MARGIN_DEG,
    poses_from: Annotated[Optional[Path], typer.Option("--poses-from", help="Measure the poses of this joint-angle CSV (e.g. from `calsim poses`) instead of random ones.")] = None,
    outliers: OutliersOpt = None,
    tool_frame: ToolFrameOpt = "dh",
    targets: Annotated[Optional[str], typer.Option(help="Measure several targets per pose, 'x,y,z;x,y,z;...' mm in the flange (--tool-frame); CSV columns x1_mm,...,xK_mm.")] = None,
    compliance: Annotated[str, typer.Option(help="Joint compliance of the measured arm: off, or kr10 (the gravity sag, solved in MuJoCo).")] = "off",
    payload_kg: Annotated[Optional[float], typer.Option(help="With --compliance: payload on the flange, kg (default: the preset's, kr10 10 kg).")] = None,
    encoder_step_deg: Annotated[float, typer.Option(help="Encoder resolution of the recorded joint angles, deg (0: exact).")] = 0.0,
    backlash_deg: Annotated[float, typer.Option(help="Dead band of every joint's transmission, deg (0: none).")] = 0.0,
    gear_error: Annotated[Optional[str], typer.Option(help=options.GEAR_HELP)] = None,
    thermal_drift: options.ThermalDriftOpt = None,
) -> None:
    """Measure the perturbed arm with the virtual laser tracker and write a dataset."""
    options.check_ranges(locals())
    robot = options.robot_choice(robot, tip_link, base_link)
    from calsim.sim.campaign import simulate as simulate_campaign  # MuJoCo: imported when the command runs
    from calsim.sim.tracker import TrackerPlacement

    outputs.check_outputs(dataset_outputs("--out", out), dataset_inputs("--poses-from", poses_from) + options.robot_inputs(robot))
    gross = options.parse_outliers(outliers)
    if targets is not None and tool_offset is not None:
        raise InputError("give --tool-offset (one target) or --targets (several), not both")
    arm = options.robot_with_tool(robot, tool_offset, "dh" if targets is not None else tool_frame)
    offsets = options.parse_targets(targets, arm, tool_frame) if targets is not None else None
    world = options.error_world(errors, arm, error_seed, error_length_mm, error_angle_rad)
    effects = _joint_effects(arm, compliance, payload_kg, encoder_step_deg, backlash_deg, gear_error)
    noise = options.noise_model(noise_model, noise_mm)
    from calsim.sim.thermal import ThermalDrift

    drift = None if thermal_drift is None else ThermalDrift.parse(thermal_drift)
    placement = TrackerPlacement()
    if tracker_pos is not None:
        placement = TrackerPlacement(options.parse_vector(tracker_pos, 3, "--tracker-pos"), placement.rpy_deg)
    if poses < 1:
        raise InputError(f"--poses must be at least 1, got {poses}")
    q_deg = read_poses(poses_from, arm.n_joints, arm.joint_units) if poses_from is not None else None
    if q_deg is not None:
        outside = np.any((arm.q_from_file(q_deg) < arm.limits[:, 0]) | (arm.q_from_file(q_deg) > arm.limits[:, 1]), axis=1)
        if outside.any():
            raise InputError(f"{poses_from}: {int(outside.sum())} poses lie outside the joint limits of {arm.name} (first: row {int(np.argmax(outside)) + 1})")
    dataset = simulate_campaign(
        world, None, poses if q_deg is None else len(q_deg), noise=noise, seed=seed, placement=placement, margin_deg=margin_deg, q_deg=q_deg,
        extra_meta={"error_set": errors}, outliers=gross, targets_mm=offsets, effects=effects, thermal=drift,
    )
    write_dataset(out, dataset)
    typer.echo(f"wrote {dataset.n_poses} poses" + (f" x {dataset.n_targets} targets" if dataset.n_targets > 1 else "") + f" to {out} (+ {out.with_suffix('.json').name})")


def _joint_effects(arm, compliance: str, payload_kg: float | None, encoder_step_deg: float, backlash_deg: float, gear_error: str | None = None):
    """The non-geometric effects ``simulate`` measures with (sim/joint_effects.py), as a study's axes give them."""
    from calsim.sim.compliance import PRESETS
    from calsim.sim.joint_effects import JointEffects

    spring = None
    if compliance != "off":
        if compliance not in PRESETS:
            raise InputError(f"unknown --compliance {compliance!r}; choose off or {', '.join(PRESETS)}")
        spring = PRESETS[compliance]
        if spring.n_joints != arm.n_joints:
            raise InputError(f"--compliance {compliance} describes {spring.n_joints} joints, robot {arm.name} has {arm.n_joints}")
        if payload_kg is not None:
            spring = spring.with_payload(payload_kg)
    elif payload_kg is not None:
        raise InputError("--payload-kg loads a compliant arm: give --compliance too (e.g. --compliance kr10)")
    gear = options.gear_effects(gear_error, arm.n_joints)
    return JointEffects(encoder_step_deg, backlash_deg, spring, gear.gear_error if gear is not None else None)


@app.command("export-mjcf")
def export_mjcf(
    out: Annotated[Path, typer.Option("--out", help="MJCF XML file to write.")],
    robot: Annotated[Optional[str], typer.Option("--robot", help="Preset name or path to a robot TOML file (default kr10-paper, or the robot of --from).")] = None,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    errors: Annotated[Optional[str], typer.Option("--errors", help="Error set: table2, zero, random or realistic (default zero).")] = None,
    error_seed: ErrorSeedOpt = DEFAULT_ERROR_SEED,
    error_length_mm: LengthOpt = None,
    error_angle_rad: AngleOpt = None,
    tool_offset: ToolOpt = None,
    from_result: Annotated[Optional[Path], typer.Option("--from", help="Export the calibrated arm of this result.json (any model) or calibrated.toml instead of an error set.")] = None,
) -> None:
    """Write the MuJoCo scene of an arm for viewing in MuJoCo's viewer (python -m mujoco.viewer).

    The actual arm of the error set, the laser tracker at its default placement, lights, a target
    marker and an "overview" camera. The XML keeps about six significant digits, so it is for
    looking at, not for measuring.
    """
    options.check_ranges(locals())
    robot = options.robot_choice(robot, tip_link, base_link)
    from calsim.models.calibration_files import read_calibration

    from .exports import arm_mjcf, check_export_formats, viewing_xml  # MuJoCo: imported when the command runs

    inputs = options.robot_inputs(robot) + ([("--from", from_result)] if from_result is not None else [])
    outputs.check_outputs([("--out", out)], inputs)
    if from_result is not None:
        if errors is not None:
            raise InputError("give --errors or --from, not both")
        calibrated = read_calibration(from_result, robot)  # result.json of any model, or a calibrated.toml
        check_export_formats(calibrated.model, None, out)  # a lumped gravity sag has no MJCF form: refused, never dropped
        if tool_offset is not None:
            calibrated = replace(calibrated, nominal=calibrated.nominal.with_tool(options.parse_vector(tool_offset, 3, "--tool-offset")))
        files = {out: arm_mjcf(calibrated)}
    else:
        arm = options.robot_with_tool(robot or DEFAULT_ROBOT, tool_offset)
        world = options.error_world(errors or "zero", arm, error_seed, error_length_mm, error_angle_rad)
        files = {out: viewing_xml(world)}
    outputs.write_files(files)
    typer.echo(f"wrote {out}; view it with: python -m mujoco.viewer --mjcf={out}")
