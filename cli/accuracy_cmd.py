"""``calsim accuracy``: the ISO 9283-style accuracy test in the simulated world (optim/studies/accuracy.py)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Optional

import typer

from calsim.files import outputs
from calsim.files.exceptions import InputError
from calsim.models.robot import DEFAULT_ROBOT

from . import options
from .app import app


def table(doc: dict) -> str:
    """Markdown: AP / RP per point and set, mm."""
    n = len(doc["points_mm"])
    lines = ["| commands | " + " | ".join(f"AP{i + 1}" for i in range(n)) + " | AP mean | RP max |", "|---" * (n + 3) + "|"]
    for name, s in doc["sets"].items():
        lines.append(f"| {name} | " + " | ".join(f"{p['AP_mm']:.3f}" for p in s["per_point"]) + f" | {s['AP_mean_mm']:.3f} | {s['RP_max_mm']:.3f} |")
    return "\n".join(lines)


@app.command()
def accuracy(
    out: Annotated[Path, typer.Option("--out", help="JSON file of the test (per point AP / RP, the attained points).")],
    robot: Annotated[str, typer.Option(help="Preset name or robot TOML (with masses for compliance).")] = DEFAULT_ROBOT,
    errors: Annotated[str, typer.Option(help="Error set of the world.")] = "realistic",
    payload_kg: Annotated[float, typer.Option(help="Payload of the kr10 joint compliance, kg (negative: a rigid world).")] = 10.0,
    encoder_step_deg: Annotated[float, typer.Option(help="Encoder resolution, deg.")] = 0.001,
    backlash_deg: Annotated[float, typer.Option(help="Backlash of every joint, deg.")] = 0.001,
    model: Annotated[str, typer.Option(help="Identification model.")] = "joint-frames+compliance",
    poses: Annotated[int, typer.Option(help="Identification poses.")] = 50,
    cycles: Annotated[int, typer.Option(help="Cycles per point (ISO 9283: 30).")] = 30,
    targets: Annotated[Optional[Path], typer.Option(help="Your own x_mm,y_mm,z_mm points instead of the ISO cube's five.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the world's errors, poses, noise and the cycles.")] = 0,
    rrd: Annotated[Optional[Path], typer.Option(help="Also write a Rerun recording: the cube, the commanded and attained points, the arm.")] = None,
) -> None:
    """Simulate, calibrate, then AP / RP before calibration, with the calibrated geometry and with full compensation."""
    from calsim.models.error_sets import make_world
    from calsim.models.robot import load_robot
    from calsim.optim.exported import exported_arm
    from calsim.optim.studies.accuracy import CUBE_CENTRE_MM, CUBE_SIDE_MM, calibrated_world_test
    from calsim.sim.compliance import KR10
    from calsim.sim.joint_effects import JointEffects

    from .compensate_cmd import read_targets

    check_options(cycles, poses, seed, encoder_step_deg, backlash_deg, payload_kg)
    outputs.check_outputs([("--out", out), ("--rrd", rrd)], ([("--targets", targets)] if targets else []) + options.robot_inputs(robot))
    arm = load_robot(robot)
    points = None
    if targets is not None:
        points, _ = read_targets(targets, arm.n_joints, arm.joint_units)
        if points is None:
            raise InputError(f"{targets}: needs x_mm,y_mm,z_mm columns")
        check_targets(arm, points, cycles, targets)
    world = make_world(errors, arm, seed=seed)
    effects = JointEffects(encoder_step_deg, backlash_deg, None if payload_kg < 0 else replace(KR10, payload_kg=payload_kg))
    doc, cal = calibrated_world_test(arm, world, effects, model=model, poses=poses, seed=seed, points_mm=points, cycles=cycles)
    doc["world"] = {"errors": errors, "seed": seed, "effects": effects.describe()}
    if points is None:
        doc["cube"] = {"centre_mm": list(CUBE_CENTRE_MM), "side_mm": CUBE_SIDE_MM}
    where = "your --targets points" if points is not None else "the ISO cube's five points"
    text = (f"ISO 9283 pose accuracy (AP) and repeatability (RP), mm, at {where}, {cycles} cycles each, "
            f"world {errors} (seed {seed}); rows: the commands sent\n" + table(doc))
    if rrd is not None:
        from .accuracy_recording import write_accuracy_recording

        write_accuracy_recording(rrd, doc, text, exported_arm(cal)[0], None if points is not None else (CUBE_CENTRE_MM, CUBE_SIDE_MM))
    missed = unreached(doc)
    if missed:
        doc["unreached"] = missed
    outputs.write_files({out: json.dumps(doc, indent=2) + "\n"})
    typer.echo(text)
    for line in missed:
        typer.echo(f"calsim: warning: {line}; its AP is the miss distance, not the arm's accuracy", err=True)
    ratio = (f"compensated AP mean / predicted = {doc['compensated_AP_over_predicted']:.2f}" if not missed
             else f"compensated AP mean / predicted not stated: {len(missed)} point(s) unreachable")
    typer.echo(f"calibration: held-out mean {doc['held_out_mean_mm']:.4f} mm, predicted {doc['predicted_held_out_mm']:.4f} mm; {ratio}; wrote {out}" + (f" and {rrd}" if rrd is not None else ""))


MAX_CYCLES = 10_000  # ISO 9283 asks for 30; each cycle simulates every point of every command set
MAX_CYCLE_POINTS = 200_000  # cycles x points: the attained positions are kept, and written, per set
REACH_MARGIN = 1.05  # the simulated world's arm differs from the nominal by millimetres, not by 5 %


def check_options(cycles: int, poses: int, seed: int, encoder_step_deg: float, backlash_deg: float, payload_kg: float) -> None:
    """The command's ranges (cli/options.py LIMITS where an option shares its name), before any work."""
    options.check_range("--cycles", cycles, options.Limit(2, MAX_CYCLES, True, why="ISO 9283 asks for 30; each cycle re-runs every point"))
    options.check_ranges({"poses": poses, "seed": seed, "encoder_step_deg": encoder_step_deg, "backlash_deg": backlash_deg})
    if payload_kg >= 0:  # negative: a rigid world
        options.check_range("--payload-kg", payload_kg, options.LIMITS["payload_kg"])
    elif not math.isfinite(payload_kg):
        raise InputError(f"--payload-kg must be a finite number, got {payload_kg}")


def check_targets(arm, points, cycles: int, source) -> None:
    """--targets points (P, 3) mm: not so many that the cycles outgrow memory, and within the arm's reach."""
    import numpy as np

    if cycles * len(points) > MAX_CYCLE_POINTS:
        raise InputError(f"{source}: {len(points)} points x {cycles} cycles is more than {MAX_CYCLE_POINTS} simulated positions per command set")
    from calsim.models.robot_ranges import reach_bound_mm

    reach = REACH_MARGIN * reach_bound_mm(arm)
    distance = np.linalg.norm(points - arm.base[:3, 3], axis=1)
    far = np.flatnonzero(distance > reach)
    if len(far):
        i = int(far[0])
        raise InputError(
            f"{source}: point {i + 1} ({', '.join(f'{v:g}' for v in points[i])}) mm lies {distance[i]:.0f} mm from the arm's base (DH frame 0); "
            f"{arm.name} reaches at most {reach:.0f} mm from it: unreachable" + (f" ({len(far)} such points)" if len(far) > 1 else "")
        )


def unreached(doc: dict) -> list[str]:
    """One line per point some command set could not reach (its inverse kinematics' status), else []."""
    out = []
    for i, point in enumerate(doc["points_mm"]):
        bad = {name: s["status"][i] for name, s in doc["sets"].items() if s["status"][i] != "ok"}
        if bad:
            where = ", ".join(f"{name}: {status}" for name, status in bad.items())
            out.append(f"point {i + 1} ({', '.join(f'{v:g}' for v in point)}) mm was not reached ({where})")
    return out
