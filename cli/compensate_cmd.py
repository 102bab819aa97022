"""``calsim compensate``: corrected joint commands from a calibration (optim/compensation.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer

from calsim.files import outputs
from calsim.models.csv_numbers import shorten
from calsim.models.dataset import read_number_table
from calsim.files.exceptions import InputError
from calsim.models.pose_files import POSITION_COLUMNS, pose_header

from . import options
from .app import app


def read_targets(path: Path, n_joints: int, joint_units=None) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(positions (N, 3) mm or None, joint variables (N, J) in file units or None) of a targets / program CSV.

    Joint columns are q1_deg..qJ_deg, ``qi_mm`` for a prismatic joint (``joint_units``, the robot's)."""
    names, values = read_number_table(path, "targets file")  # NaN / inf / ragged rows: one-line errors
    joints = [n for n in names if n.startswith("q")]
    expected = pose_header(n_joints, joint_units)
    if joints and len(joints) != n_joints:
        raise InputError(f"{path}: has {len(joints)} joint columns, the robot has {n_joints} joints")
    if joints and joints != expected:
        raise InputError(f"{path}: joint columns must be {','.join(expected)}, got {shorten(','.join(joints), 240)}")
    has_xyz = all(c in names for c in POSITION_COLUMNS)
    if names not in (POSITION_COLUMNS + joints, joints + POSITION_COLUMNS, joints) or not names:
        raise InputError(f"{path}: header must be x_mm,y_mm,z_mm (optionally with {','.join(expected)}) or {','.join(expected)} (a program), got {shorten(','.join(names), 240)}")
    xyz = values[:, [names.index(c) for c in POSITION_COLUMNS]] if has_xyz else None
    q = values[:, [names.index(c) for c in joints]] if joints else None
    return xyz, q


HOLDS = ("auto", "position", "pose")
HOLD_HELP = ("A program's rows hold the nominal model's 'position' of the measured point, or its 'pose' (and the flange orientation); "
             "'auto': pose when the calibration measured orientation (full-pose rows, or 3+ targets not on one line), else position.")
COLLINEAR_MM = 1.0  # several targets whose spread off their best line is below this measure no orientation


def orientation_measured(calibration: Path) -> bool:
    """True when the calibration measured the flange orientation: a result.json of full-pose rows (its
    ``columns`` name orientation columns) or of three or more targets not on one line (``frames.tool.offsets_mm``
    or ``nominal_offsets_mm`` spread by COLLINEAR_MM or more off their best line). A calibrated.toml records no
    measurement: False."""
    from calsim.models.calibration_files import TOML_SUFFIX, read_result

    if calibration.suffix.lower() == TOML_SUFFIX:
        return False
    doc = read_result(calibration)
    columns = doc.get("columns")
    if isinstance(columns, dict) and columns.get("orientation"):
        return True
    tool = (doc.get("frames") or {}).get("tool") or {}
    offsets = tool.get("offsets_mm", tool.get("nominal_offsets_mm"))
    try:
        points = np.asarray(offsets, float)
    except (TypeError, ValueError):
        return False
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3 or not np.all(np.isfinite(points)):
        return False
    spread = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return bool(spread[1] >= COLLINEAR_MM)


def commands_csv(q_deg: np.ndarray, status, joint_units=None) -> str:
    """q1_deg..qJ_deg (qi_mm for a prismatic joint),status rows."""
    lines = [",".join(pose_header(q_deg.shape[1], joint_units) + ["status"])]
    lines += [",".join([*(repr(float(v)) for v in row), s]) for row, s in zip(q_deg, status)]
    return "\n".join(lines) + "\n"


@app.command()
def compensate(
    targets: Annotated[Path, typer.Argument(help="CSV of x_mm,y_mm,z_mm targets (optionally q1_deg.. nominal solutions; qi_mm for a prismatic joint), or of q1_deg.. nominal joint targets (a program).")],
    calibration: Annotated[Path, typer.Option("--calibration", help="result.json of calsim calibrate / run, or its calibrated.toml.")],
    out: Annotated[Path, typer.Option("--out", help="Commands CSV to write: q1_deg..qJ_deg,status (qi_mm for a prismatic joint), same row order.")],
    robot: Annotated[Optional[str], typer.Option(help="The nominal robot (default: the result's); must be the one it was identified on.")] = None,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    hold: Annotated[str, typer.Option(help=HOLD_HELP)] = "auto",
) -> None:
    """Joint commands that reach the targets on the calibrated model (a program: what the calibration determined of the nominal poses, with the least joint change)."""
    from calsim.optim.compensation import Hold, compensate_program, compensate_targets, slide_mm_per_rad

    from calsim.models.calibration_files import read_calibration

    if hold not in HOLDS:
        raise InputError(f"--hold must be one of {', '.join(HOLDS)}, got {hold!r}")
    robot = options.robot_choice(robot, tip_link, base_link)
    outputs.check_outputs([("--out", out)], [("TARGETS", targets), ("--calibration", calibration)] + options.robot_inputs(robot))
    arm = read_calibration(calibration, robot)  # result.json of any model, or a calibrated.toml
    nominal = arm.nominal
    xyz, q_file = read_targets(targets, arm.n_joints, nominal.joint_units)
    if q_file is not None:
        lower, upper = nominal.q_to_file(nominal.limits.T)  # deg, or mm for a prismatic joint
        outside = np.flatnonzero(np.any((q_file < lower - 1e-9) | (q_file > upper + 1e-9), axis=1))
        if outside.size:
            raise InputError(f"{targets}: row {outside[0] + 1} has joint values outside the robot's ranges")
    note = ""
    if xyz is None:
        measured = orientation_measured(calibration)
        held = Hold(hold) if hold != "auto" else Hold.POSE if measured else Hold.POSITION
        result = compensate_program(arm, nominal.q_from_file(q_file), hold=held)
        why = "" if hold != "auto" else " (the calibration measured orientation)" if measured else " (the calibration measured no orientation)"
        slide = f"; a slide's 1 mm counts as 1/{slide_mm_per_rad(arm):.0f} rad" if any(nominal.prismatic) else ""
        note = f"; held: {held.value}{why}; least joint change from the program{slide}"
    else:
        result, _ = compensate_targets(arm, xyz, None if q_file is None else nominal.q_from_file(q_file))
    outputs.write_files({out: commands_csv(nominal.q_to_file(result.q_rad), result.status, nominal.joint_units)})
    bad = sum(s != "ok" for s in result.status)
    typer.echo(f"wrote {out}: {len(result.status)} rows, {len(result.status) - bad} ok" + (f", {bad} not reached (see the status column)" if bad else "") + note)
