"""``calsim identifiability``: which error parameters a pose set can determine, and how well."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import numpy as np
import typer

from calsim.models.dataset import sidecar_path
from calsim.models.error_sets import length_mask, param_names
from calsim.files.exceptions import InputError
from calsim.models.robot import DEFAULT_ROBOT, Robot, load_robot

from . import options
from .app import app
from .defaults import DEFAULT_MODEL

if TYPE_CHECKING:
    from calsim.optim.identifiability import IdentifiabilityReport

DEFAULT_POSES = 20

RobotOpt = Annotated[
    Optional[str], typer.Option("--robot", help="Preset, robot TOML or URDF (with --tip-link) (default: the CSV sidecar's, else kr10-paper).")
]
ToolOpt = Annotated[
    Optional[str], typer.Option(help="Target in the flange frame, 'x,y,z' mm (default: CSV sidecar, else robot file).")
]
FromOpt = Annotated[Optional[Path], typer.Option("--from", help="Take the joint angles from this measurement CSV.")]


@app.command("identifiability")
def identifiability(
    robot: RobotOpt = None,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    poses: Annotated[Optional[int], typer.Option(help=f"Number of random poses (default {DEFAULT_POSES}).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the random poses.")] = 0,
    tool_offset: ToolOpt = None,
    from_csv: FromOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
    estimate: Annotated[Optional[str], typer.Option(help="Also estimate frames: base, tool or base,tool (their parameters join the analysis).")] = None,
    targets: Annotated[Optional[str], typer.Option(help="Several targets per pose, 'x,y,z;x,y,z;...' mm in DH frame J (random poses only).")] = None,
    model: Annotated[str, typer.Option(help="Identification model <geometric>[+compliance] (see `calsim models`).")] = DEFAULT_MODEL,
    payload_kg: Annotated[Optional[float], typer.Option(help="+compliance: payload on the flange, kg (default: the --from sidecar's, else 0).")] = None,
    fix: options.FixOpt = None,
    free: options.FreeOpt = None,
    joint_columns: options.JointColumnsOpt = None,
    point_columns: options.PointColumnsOpt = None,
    units: options.UnitsOpt = "mm",
    angle_units: options.AngleUnitsOpt = "deg",
) -> None:
    """Rank, identifiable basis, dependencies and observability indices of a model's parameters (default: the DH errors)."""
    options.check_ranges(locals())
    robot = options.robot_choice(robot, tip_link, base_link)
    # numba, scipy and MuJoCo: imported when the command runs, not for --help
    from calsim.models import kinematics
    from calsim.optim.frames import FrameModel, distinct_targets, parse_estimate
    from calsim.optim.identifiability import analyse, analyse_model, analyse_robot
    from calsim.optim.idmodels import SEVERAL_TARGETS, get_model
    from calsim.optim.selection import describe as describe_selection
    from calsim.optim.selection import free_mask
    from calsim.sim.poses import sample_poses
    from calsim.sim.campaign import campaign_rngs
    from calsim.sim.tracker import VirtualTracker

    spec = get_model(model)
    columns = options.column_spec(joint_columns, point_columns, units, angle_units)
    meta = None
    if from_csv is not None:
        if poses is not None:
            raise InputError("give either --poses (random poses) or --from (poses of a dataset), not both")
        if targets is not None:
            raise InputError("--targets is for random poses; a dataset's sidecar gives its targets (tool_offsets_mm)")
        arm, q_rad, source, meta = _dataset_poses(from_csv, robot, tool_offset, columns)
    else:
        n = DEFAULT_POSES if poses is None else poses
        if n < 1:
            raise InputError(f"--poses must be at least 1, got {n}")
        arm = options.robot_with_tool(DEFAULT_ROBOT if robot is None else robot, tool_offset)
        # the nominal arm is enough for collision checks: the sampler only needs plausible poses
        tracker = VirtualTracker(arm, np.zeros((arm.n_joints, 4)))
        pose_rng, _ = campaign_rngs(seed)  # the same poses `calsim simulate --seed` measures
        q_rad = arm.q_from_file(sample_poses(tracker, n, pose_rng))
        source = f"{n} random poses, seed {seed}"
        if targets is not None:
            offsets = options.parse_targets(targets, arm)
            q_rad = kinematics.prepare_poses(arm, np.repeat(q_rad, len(offsets), axis=0), np.tile(offsets, (n, 1)))
            source += f", {len(offsets)} targets each"
    blocks = parse_estimate(estimate)
    ident = spec.build(arm, meta=meta, payload_kg=payload_kg)
    selection = None
    if isinstance(q_rad, kinematics.PoseSet) and spec.name not in SEVERAL_TARGETS:
        raise InputError(f"several targets per pose work with the dh model only (and its subset offsets); model {spec.name!r} takes one target per pose")
    if fix is not None or free is not None:  # the report of the free parameters only
        frames = FrameModel()
        if blocks:
            plate = distinct_targets(arm, q_rad) if "tool" in blocks else None
            frames = FrameModel(base="base" in blocks, tool="tool" in blocks, plate_targets_mm=plate)
        names = list(ident.names) + frames.block_names
        lengths = np.concatenate([ident.length_mask, frames.block_length_mask])
        mask = free_mask(ident.names, frames.n_extra, fix, free)
        size = len(names)
        if not _count(q_rad):
            jac = np.zeros((0, 3, size))
        elif blocks:
            jac = frames.jacobian(ident, np.zeros(size), q_rad)
        else:
            jac = ident.jacobian(np.zeros(size), q_rad)
        report = analyse(np.asarray(jac)[..., mask], [n for n, m in zip(names, mask) if m], lengths[mask])
        selection = describe_selection(ident.names, mask, fix, free)
    elif blocks:
        plate = distinct_targets(arm, q_rad) if "tool" in blocks else None  # several targets: the plate's 6-DoF placement
        frames = FrameModel(base="base" in blocks, tool="tool" in blocks, plate_targets_mm=plate)
        size = ident.n_params + frames.n_extra
        jac = frames.jacobian(ident, np.zeros(size), q_rad) if _count(q_rad) else np.zeros((0, 3, size))
        report = analyse(jac, list(ident.names) + frames.block_names, np.concatenate([ident.length_mask, frames.block_length_mask]))
    elif isinstance(q_rad, kinematics.PoseSet):
        report = analyse(kinematics.jacobian(arm, np.zeros(arm.n_params), q_rad), param_names(arm.n_joints), length_mask(arm.n_joints))
    elif spec.name == DEFAULT_MODEL:
        report = analyse_robot(arm, q_rad)
    else:
        report = analyse_model(ident, q_rad)
    if spec.name != DEFAULT_MODEL:
        source += f", model {spec.name}"
    if as_json:
        typer.echo(json.dumps({**report.to_dict(), **({"selection": selection} if selection else {})}, indent=2))
    else:
        text = _describe(report, arm, source)
        if selection:
            text += f"\nfixed at nominal by --fix / --free ({len(selection['fixed'])}): {' '.join(selection['fixed']) or '-'}"
        typer.echo(text)


def _count(q_or_poses) -> int:
    from calsim.models import kinematics

    return q_or_poses.n if isinstance(q_or_poses, kinematics.PoseSet) else len(q_or_poses)


def _dataset_poses(path: Path, robot: str | None, tool_offset: str | None, columns=None) -> tuple[Robot, np.ndarray, str, dict]:
    """Robot, joint variables (N, J) rad (mm for a slide), a description and the sidecar, from a dataset CSV."""
    from calsim.models import kinematics

    data = options.read_measurements(path, robot, options.column_spec() if columns is None else columns)
    arm = load_robot(options.dataset_robot(robot, data, path))
    if data.n_joints != arm.n_joints:
        raise InputError(f"{path}: has {data.n_joints} joint columns, robot {arm.name} has {arm.n_joints} joints")
    from calsim.optim.problem import check_joint_units

    check_joint_units(arm, data)
    if tool_offset is not None:
        arm = arm.with_tool(options.parse_vector(tool_offset, 3, "--tool-offset"), options.tool_frame_of(arm, "dh"))
    elif "tool_offset_mm" in data.meta:
        offset = data.meta["tool_offset_mm"]
        if not isinstance(offset, list):
            raise InputError(f"{sidecar_path(path)}: tool_offset_mm must be a list of three numbers, got {offset!r}")
        try:
            arm = arm.with_tool(offset)
        except (TypeError, ValueError):  # InputError is a ValueError: one message for every bad form
            where = sidecar_path(path)
            raise InputError(f"{where}: tool_offset_mm must be three finite numbers, got {offset!r}") from None
    if data.n_targets > 1:  # one row per (pose, target), each with its own offset
        if tool_offset is not None:
            raise InputError(f"{path}: measures {data.n_targets} targets per pose (sidecar tool_offsets_mm); drop --tool-offset")
        return arm, kinematics.prepare_poses(arm, data.q, data.targets_mm), f"{data.n_poses} poses x {data.n_targets} targets from {path}", data.meta
    return arm, data.q, f"{data.n} poses from {path}", data.meta


def _describe(report: IdentifiabilityReport, arm: Robot, source: str) -> str:
    tool = ", ".join(f"{v:g}" for v in arm.tool_offset_mm)
    cond = report.condition_number
    obs = report.observability
    lines = [
        f"robot {arm.name}, target ({tool}) mm in the flange frame, {source}",
        f"rank {report.rank} of {report.n_params} parameters"
        + (f", condition number {cond:.4g} (column-scaled, on the basis)" if math.isfinite(cond) else ""),
        f"identifiable basis ({len(report.identifiable)}): {' '.join(report.identifiable) or '-'}",
        f"not separately identifiable ({len(report.dependent)}): {' '.join(report.dependent) or '-'}",
        f"  unobservable (no effect on the measurements): {' '.join(report.unobservable) or '-'}",
        "  identifiable combinations:" + ("" if report.combinations else " -"),
        *(f"    {c}" for c in report.combinations),
        "observability (larger is better): " + "  ".join(f"{k} {v:.4g}" for k, v in obs.items()),
    ]
    return "\n".join(lines)
