"""``calsim plan``: the fewest poses the tracker can see that reach a target accuracy, in measuring order.

The library calls are optim/studies/plan_campaign.py (pool, tracker's view, plan, verification);
this module parses options, writes plan.csv (joint columns in measuring order and the predicted
held-out error after each pose), plan.json (the curve, criterion, pool, rejected candidates by
cause, the verification) and plan.png (the curve), all or nothing, and prints a short summary.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from calsim.files import outputs
from calsim.files.exceptions import InputError
from calsim.models.dataset import dataset_inputs, dataset_outputs, sidecar_path
from calsim.models.pool_rows import rows_path, selected_rows_text
from calsim.models.pose_files import PLAN_COLUMNS, pose_header, read_poses
from calsim.models.robot import DEFAULT_ROBOT

from . import options
from .app import app
from .defaults import DEFAULT_ERROR_SEED, DEFAULT_MARGIN_DEG, ERROR_SEED_HELP

DEFAULT_POOL = 5000  # optim/studies/plan_campaign.DEFAULT_PLAN_POOL, repeated so the help imports no MuJoCo
DEFAULT_RANDOM_SETS = 5


@app.command("plan")
def plan(
    out: Annotated[Path, typer.Option("--out", help="Plan CSV to write (q1_deg..qN_deg, predicted_mm); report in <stem>.json, curve in <stem>.png.")],
    noise_mm: Annotated[float, typer.Option(help="Isotropic measurement noise sigma per axis, mm.")],
    target_mm: Annotated[float, typer.Option(help="Held-out mean error to reach, mm (against the true positions).")],
    tracker: Annotated[str, typer.Option(help="Tracker position in the robot base frame, 'x,y,z' mm, or auto (8 placements 2.5 m around the base at 0.8 m; the one needing the fewest poses).")],
    robot: Annotated[str, typer.Option(help="Preset, robot TOML or URDF file (with --tip-link).")] = DEFAULT_ROBOT,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    model: Annotated[str, typer.Option(help="Identification model the poses are chosen for (calsim models).")] = "dh",
    pool: Annotated[Optional[Path], typer.Option("--pool", help="Take the candidates from this joint-angle or measurement CSV.")] = None,
    pool_size: Annotated[Optional[int], typer.Option("--from", help=f"Random collision-free candidates (default {DEFAULT_POOL}).")] = None,
    smr_angle_deg: Annotated[float, typer.Option(help="Reflector acceptance half-angle about its axis, deg.")] = 30.0,
    smr_normal: Annotated[Optional[str], typer.Option(help="Reflector axis in the flange frame 'nx,ny,nz' (default the flange z axis).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the random pool, the workspace and the verification.")] = 0,
    margin_deg: Annotated[float, typer.Option(help="Random pool: keep joints this far inside their limits.")] = DEFAULT_MARGIN_DEG,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm.")] = None,
    assurance: Annotated[str, typer.Option(help="p95 (default): the 95th percentile over campaigns of the held-out mean error <= target; mean: its expectation <= target (fewer poses, reached about half the time).")] = "p95",
    rrd: Annotated[Optional[Path], typer.Option(help="Also write a Rerun recording: the curve, the arm at each planned pose and the beam.")] = None,
    verify: Annotated[bool, typer.Option("--verify", help="Measure the plan in the simulated world, calibrate (LM), report the held-out error.")] = False,
    random_sets: Annotated[int, typer.Option(help="--verify: random sets of the plan's size to compare with.")] = DEFAULT_RANDOM_SETS,
    errors: Annotated[str, typer.Option("--errors", help="--verify: error set table2, zero, random or realistic (docs/world.md).")] = "table2",
    error_seed: Annotated[int, typer.Option(help="--verify: " + ERROR_SEED_HELP)] = DEFAULT_ERROR_SEED,
    error_length_mm: Annotated[Optional[float], typer.Option(help="--verify: random error set length bound, mm.")] = None,
    error_angle_rad: Annotated[Optional[float], typer.Option(help="--verify: random error set angle bound, rad.")] = None,
    outliers: Annotated[Optional[str], typer.Option(help="--verify: gross errors on a fraction of the planned poses, FRACTION[:SIZE_MM].")] = None,
    compliance: Annotated[str, typer.Option(help="--verify: joint compliance of the measured arm: off or kr10.")] = "off",
    payload_kg: Annotated[Optional[float], typer.Option(help="--verify with --compliance: payload, kg.")] = None,
    encoder_step_deg: Annotated[float, typer.Option(help="--verify: encoder resolution of the recorded angles, deg.")] = 0.0,
    backlash_deg: Annotated[float, typer.Option(help="--verify: dead band of every joint's transmission, deg.")] = 0.0,
    gear_error: Annotated[Optional[str], typer.Option(help="--verify: " + options.GEAR_HELP)] = None,
) -> None:
    """Plan the fewest visible poses whose predicted held-out error reaches --target-mm (I-optimal, MuJoCo line of sight)."""
    options.check_ranges(locals())
    robot = options.robot_choice(robot, tip_link, base_link)
    from calsim.optim.idmodels import get_model  # numba, scipy, MuJoCo: imported when the command runs
    from calsim.optim.studies.plan_campaign import auto_placements, plan_best_placement, plan_campaign, verify_plan
    from calsim.sim.visibility import LineOfSight

    from . import plan_plot
    from .data_commands import _joint_effects

    if pool is not None and pool_size is not None:
        raise InputError("give either --from N (random candidates) or --pool CSV, not both")
    if pool_size is not None and pool_size < 1:
        raise InputError(f"--from must be at least 1 candidate pose, got {pool_size}")
    if random_sets < 0:
        raise InputError(f"--random-sets must be at least 0, got {random_sets}")
    model = get_model(model).name
    arm = options.robot_with_tool(robot, tool_offset)
    auto = tracker.strip().lower() == "auto"
    sight = LineOfSight(auto_placements()[0] if auto else options.parse_vector(tracker, 3, "--tracker"),
                        options.parse_vector(smr_normal, 3, "--smr-normal") if smr_normal is not None else (0.0, 0.0, 1.0), smr_angle_deg)
    png = out.with_suffix(".png")
    drawn = plan_plot.available()
    rows_file = rows_path(out) if pool is not None else None
    outputs.check_outputs(dataset_outputs("--out", out) + ([("--out", png)] if drawn else []) + (dataset_outputs("--out", rows_file) if rows_file else [])
                          + ([("--rrd", rrd)] if rrd is not None else []),
                          dataset_inputs("--pool", pool) + options.robot_inputs(robot))
    world = world_options = None
    if verify:  # reject bad world options before any work
        world = options.error_world(errors, arm, error_seed, error_length_mm, error_angle_rad)
        effects = _joint_effects(arm, compliance, payload_kg, encoder_step_deg, backlash_deg, gear_error)
        world_options = {"effects": effects if effects.active else None, "outliers": options.parse_outliers(outliers)}
    pool_deg = source = None
    if pool is not None:
        pool_deg, source = read_poses(pool, arm.n_joints, arm.joint_units), {"file": str(pool)}
    plan_options = dict(noise_mm=noise_mm, target_mm=target_mm, pool_deg=pool_deg, pool_n=DEFAULT_POOL if pool_size is None else pool_size,
                        seed=seed, margin_deg=margin_deg, source=source, figure=assurance)
    placements = None
    if auto:
        campaign, placements = plan_best_placement(arm, model, sight, auto_placements(), **plan_options)
    else:
        campaign = plan_campaign(arm, model, sight, **plan_options)
    report = {"robot": arm.source or arm.name, "tool_offset_mm": list(arm.tool_offset_mm), "seed": seed, **campaign.to_dict()}
    if placements is not None:
        report["tracker_auto"] = placements
    checked = None
    if verify:
        checked = verify_plan(world, campaign, noise_mm=noise_mm, seed=seed, random_sets=random_sets, **world_options)
        report["verification"] = {"errors": errors, "error_seed": error_seed, "world": world.describe(), **checked.to_dict()}
    files = {out: plan_csv_text(campaign.poses_deg, campaign.plan.curve, arm.joint_units), sidecar_path(out): json.dumps(report, indent=2) + "\n"}
    if rows_file is not None:  # the planned rows with every column of the pool file (and its sidecar), in measuring order
        files[rows_file] = selected_rows_text(pool, campaign.pool_rows)
        if sidecar_path(pool).is_file():
            files[sidecar_path(rows_file)] = sidecar_path(pool).read_bytes()
    if drawn:
        where = ",".join(f"{v:g}" for v in campaign.sight.tracker_mm)
        title = f"calsim plan: {arm.name}, {model}, sigma {noise_mm:g} mm, tracker {where} mm"
        files[png] = plan_plot.plan_png(list(campaign.plan.curve), target_mm, title, checked.to_dict() if checked else None)
    if rrd is not None:
        from .plan_recording import write_plan_recording

        write_plan_recording(rrd, arm, campaign, checked.to_dict() if checked else None, pending=files)
    outputs.write_files(files)
    if placements is not None:
        for row in placements:
            where = ",".join(f"{v:g}" for v in row["tracker_mm"])
            typer.echo(f"tracker at {where} mm: " + (f"{row['n_poses']} poses, predicted {row['predicted_mm']:.4g} mm" if row["n_poses"] else "target not reached"))
        typer.echo(f"kept the tracker at {','.join(f'{v:g}' for v in campaign.sight.tracker_mm)} mm")
    typer.echo(describe(campaign, checked))
    typer.echo(f"wrote {out} (+ {sidecar_path(out).name}" + (f", {png.name})" if drawn else "; no plot: install pillow for it)")
               + (f"; the planned rows of {pool.name} in {rows_file.name}" if rows_file else "") + (f"; recording {rrd}" if rrd is not None else ""))


def plan_csv_text(q_deg, curve, joint_units=None) -> str:
    """The planned poses (n, J) in measuring order, joint values with ``repr``, and the predicted error after each (empty while undefined)."""
    lines = [",".join(pose_header(len(q_deg[0]), joint_units) + PLAN_COLUMNS)]
    for row, value in zip(q_deg, curve):
        lines.append(",".join([repr(float(v)) for v in row] + ["" if value is None else repr(float(value))]))
    return "\n".join(lines) + "\n"


def describe(campaign, checked) -> str:
    p, pool = campaign.plan, campaign.pool
    rejected = ", ".join(f"{k} {v}" for k, v in pool.rejected().items())
    lines = [
        f"candidates: {int(pool.visible.sum())} of {len(pool.q_deg)} visible (rejected: {rejected})",
        f"plan: {p.n} poses for {campaign.model} ({p.rank} identifiable quantities), predicted held-out mean error {p.predicted_mm:.4g} mm"
        + (f" (one campaign's 5-95 %: {p.range_5_95_mm[0]:.4g}-{p.range_5_95_mm[1]:.4g} mm)" if p.range_5_95_mm else "")
        + f"; {'its 95th percentile' if p.figure == 'p95' else 'the mean'} is <= target {p.target_mm:g} mm at sigma {p.noise_mm:g} mm",
    ]
    if p.not_identifiable:
        lines.append(f"not identifiable from these candidates (left at nominal): {' '.join(p.not_identifiable)}")
    if checked is not None:
        randoms = " ".join(f"{v:.4g}" for v in checked.random_mm)
        line = f"verified (LM, {checked.n_poses} poses measured in the world): held-out mean error {checked.planned_mm:.4g} mm (predicted {p.predicted_mm:.4g})"
        if checked.random_mm:
            line += f"; random sets of {checked.n_poses}: median {checked.random_median_mm:.4g} mm ({randoms})"
        lines.append(line)
    return "\n".join(lines)
