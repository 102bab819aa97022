"""``calsim poses-evaluate``, ``frames-evaluate``, ``uncertainty-evaluate``: the measured claims of docs/identification.md.

The experiments themselves are in optim/studies/evaluations.py; these commands parse options, print and
write the JSON. All three share one skeleton: ``_measured_arm`` (the --out check, the command's own
checks, the nominal arm, the measured arm's error table), the experiment, then ``_write_and_report``
(the configuration, the JSON, the summary lines, the closing line).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer

from calsim.files import outputs
from calsim.files.exceptions import InputError
from calsim.models.robot import DEFAULT_ROBOT

from . import options
from .app import app
from .defaults import DEFAULT_ERROR_SEED, DEFAULT_POOL, ERROR_SEED_HELP, QUIET_HELP


def say(quiet: bool, text: str) -> None:
    if not quiet:
        typer.echo(text)


def _write(out: Path, doc: dict) -> None:
    outputs.write_files({out: json.dumps(doc, indent=2, allow_nan=False) + "\n"})


def _seed_range(seeds: int, seed: int) -> list[int]:
    if seeds < 1:
        raise InputError(f"--seeds must be at least 1, got {seeds}")
    return list(range(seed, seed + seeds))


def _measured_arm(out: Path, robot: str, tool_offset: str | None, errors: str, error_seed: int, check: Callable[[], None], targets: str | None = None):
    """(nominal arm, error table of the measured arm, --targets offsets or None), checked in this order:
    --out, the command's own ``check()``, the robot and tool, the targets, the error set."""
    outputs.check_outputs([("--out", out)], options.robot_inputs(robot))
    check()
    arm = options.robot_with_tool(robot, tool_offset)
    offsets = options.parse_targets(targets, arm) if targets is not None else None
    return arm, options.error_table(errors, arm, error_seed, None, None), offsets  # the arm: not --seed's


def _write_and_report(out: Path, doc: dict, config: dict, lines: list[str], quiet: bool) -> None:
    """The document with its "config" entry to ``out``, its summary lines (not with --quiet), the closing line."""
    doc["config"] = config
    _write(out, doc)
    for line in lines:
        say(quiet, line)
    typer.echo(f"wrote {out}")  # closing line, also with --quiet


def _arm_config(arm, errors: str) -> dict:
    return {"robot": arm.source or arm.name, "tool_offset_mm": list(arm.tool_offset_mm), "errors": errors}


@app.command("poses-evaluate")
def poses_evaluate(
    out: Annotated[Path, typer.Option("--out", help="JSON file for the per-seed and summary figures.")],
    select: Annotated[int, typer.Option("--select", help="Poses per set.")] = 20,
    pool_size: Annotated[int, typer.Option("--from", help="Random candidate poses per seed.")] = DEFAULT_POOL,
    criteria: Annotated[str, typer.Option(help="Comma-separated criteria to compare with random selection.")] = "d,o3,o4,i",
    seeds: Annotated[int, typer.Option(help="Number of seeded runs (seeds --seed .. --seed + seeds - 1).")] = 10,
    seed: Annotated[int, typer.Option(help="First seed.")] = 0,
    noise_mm: Annotated[float, typer.Option(help="Isotropic noise sigma of the identification sets, mm.")] = 0.01,
    robot: Annotated[str, typer.Option(help="Preset or robot TOML.")] = DEFAULT_ROBOT,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm.")] = None,
    errors: Annotated[str, typer.Option(help="Error set of the simulated arm.")] = "table2",
    error_seed: Annotated[int, typer.Option(help=ERROR_SEED_HELP)] = DEFAULT_ERROR_SEED,
    validation_poses: Annotated[int, typer.Option(help="Held-out noise-free poses per seed.")] = 500,
    quiet: Annotated[bool, typer.Option(help=QUIET_HELP)] = False,
) -> None:
    """Held-out error of optimal vs random pose sets of the same size, over seeds (LM identification)."""
    options.check_ranges(locals())
    from calsim.optim.studies.evaluations import evaluate_poses  # heavy: imported when the command runs

    names = [c.strip() for c in criteria.split(",") if c.strip()]

    def check() -> None:
        if not names:
            raise InputError("--criteria needs at least one criterion")
        if noise_mm < 0 or validation_poses < 1:
            raise InputError("--noise-mm must be >= 0 and --validation-poses >= 1")

    arm, table, _ = _measured_arm(out, robot, tool_offset, errors, error_seed, check)
    doc = evaluate_poses(
        arm, table, select=select, pool_size=pool_size, criteria=names, seeds=_seed_range(seeds, seed), noise_mm=noise_mm,
        validation_poses=validation_poses, on_seed=lambda r: say(quiet, f"seed {r['seed']}: " + "  ".join(f"{k} {v['held_out_mean_mm']:.4f}" for k, v in r.items() if k != "seed")),
    )
    config = {**_arm_config(arm, errors), "select": select, "pool": pool_size, "noise_mm": noise_mm, "validation_poses": validation_poses, "identifier": "lm"}
    lines = []
    for name, s in doc["summary"].items():
        extra = (
            f"  beats random in {s['wins_over_random']}/{seeds} runs (expected error: {s['expected_wins_over_random']}/{seeds}), median ratio {s['median_ratio_to_random']:.3f}"
            if "wins_over_random" in s
            else ""
        )
        lines.append(f"{name:8s} held-out mean error: median {s['median_mm']:.5f} mm (expected {s['expected_median_mm']:.5f}){extra}")
    _write_and_report(out, doc, config, lines, quiet)


@app.command("frames-evaluate")
def frames_evaluate(
    out: Annotated[Path, typer.Option("--out", help="JSON file for the per-seed and summary figures.")],
    poses: Annotated[int, typer.Option(help="Identification poses per seed.")] = 50,
    seeds: Annotated[int, typer.Option(help="Number of seeded runs.")] = 10,
    seed: Annotated[int, typer.Option(help="First seed.")] = 0,
    noise_mm: Annotated[float, typer.Option(help="Isotropic noise sigma, mm.")] = 0.01,
    distance_mm: Annotated[float, typer.Option(help="Tracker distance from the base, mm.")] = 3000.0,
    angle_deg: Annotated[float, typer.Option(help="Unknown rotation of the tracker placement, deg.")] = 0.5,
    offset_mm: Annotated[float, typer.Option(help="Unknown shift of the tracker placement, mm.")] = 1.0,
    tool_offset: Annotated[str, typer.Option(help="Nominal target offset in the flange 'x,y,z' mm.")] = "30,20,100",
    tool_error_mm: Annotated[float, typer.Option(help="Unknown error of the target offset, mm.")] = 1.0,
    robot: Annotated[str, typer.Option(help="Preset or robot TOML.")] = DEFAULT_ROBOT,
    errors: Annotated[str, typer.Option(help="Error set of the simulated arm.")] = "table2",
    error_seed: Annotated[int, typer.Option(help=ERROR_SEED_HELP)] = DEFAULT_ERROR_SEED,
    validation_poses: Annotated[int, typer.Option(help="Held-out noise-free poses per seed.")] = 500,
    quiet: Annotated[bool, typer.Option(help=QUIET_HELP)] = False,
) -> None:
    """Base and tool frame identification with a misplaced tracker and an off-axis target."""
    options.check_ranges(locals())
    from calsim.optim.studies.evaluations import evaluate_frames, tracker_at

    def check() -> None:
        if min(noise_mm, angle_deg, offset_mm, tool_error_mm) < 0 or distance_mm <= 0 or poses < 1 or validation_poses < 1:
            raise InputError("noise, angle, offset and tool error must be >= 0; distance, poses and validation poses positive")

    arm, table, _ = _measured_arm(out, robot, tool_offset, errors, error_seed, check)
    doc = evaluate_frames(
        arm, table, n_poses=poses, seeds=_seed_range(seeds, seed), noise_mm=noise_mm, distance_mm=distance_mm,
        angle_deg=angle_deg, offset_mm=offset_mm, tool_error_mm=tool_error_mm, validation_poses=validation_poses,
        on_seed=lambda r: say(quiet, f"seed {r['seed']}: DH only {r['dh_only_held_out_mean_mm']:.4f} mm, with base+tool {r['frames_held_out_mean_mm']:.3g} mm, floor {r['floor_mean_mm']:.3g} mm"),
    )
    config = {
        **_arm_config(arm, errors), "poses": poses, "noise_mm": noise_mm, "distance_mm": distance_mm, "angle_deg": angle_deg, "offset_mm": offset_mm,
        "tool_error_mm": tool_error_mm, "validation_poses": validation_poses, "assumed_placement": tracker_at(distance_mm).describe(),
    }
    s = doc["summary"]
    ratio = "n/a" if s["ratio_to_floor_mean"] is None else f"{s['ratio_to_floor_mean']:.3f}"
    line = (
        f"held-out mean error, mean of {seeds} seeds: DH only {s['dh_only_held_out_mean_mm']['mean']:.4g} mm; "
        f"with base+tool {s['frames_held_out_mean_mm']['mean']:.4g} mm vs floor {s['floor_mean_mm']['mean']:.4g} mm "
        f"(ratio {ratio}); base axis direction error {s['base_axis_error_rad']['mean']:.2e} rad"
    )
    _write_and_report(out, doc, config, [line], quiet)


@app.command("uncertainty-evaluate")
def uncertainty_evaluate(
    out: Annotated[Path, typer.Option("--out", help="JSON file for the per-combination figures.")],
    poses: Annotated[int, typer.Option(help="Poses in the (fixed) identification set.")] = 20,
    reps: Annotated[int, typer.Option(help="Noisy repetitions of the measurement.")] = 200,
    noise_mm: Annotated[float, typer.Option(help="Isotropic noise sigma, mm.")] = 0.01,
    seed: Annotated[int, typer.Option(help="Seed of the poses and the noise.")] = 0,
    robot: Annotated[str, typer.Option(help="Preset or robot TOML.")] = DEFAULT_ROBOT,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm.")] = None,
    estimate: Annotated[Optional[str], typer.Option(help="Also estimate these frames: base, tool, base,tool.")] = None,
    errors: Annotated[str, typer.Option(help="Error set of the simulated arm.")] = "table2",
    error_seed: Annotated[int, typer.Option(help=ERROR_SEED_HELP)] = DEFAULT_ERROR_SEED,
    validation_poses: Annotated[int, typer.Option(help="Held-out noise-free poses.")] = 300,
    targets: Annotated[Optional[str], typer.Option(help="Several targets per pose, 'x,y,z;x,y,z;...' mm in DH frame J (both sets).")] = None,
    quiet: Annotated[bool, typer.Option(help=QUIET_HELP)] = False,
) -> None:
    """Predicted uncertainty against the spread of LM estimates over repeated noisy measurements."""
    options.check_ranges(locals())
    from calsim.optim.frames import parse_estimate
    from calsim.optim.studies.evaluations import evaluate_uncertainty

    blocks = ()

    def check() -> None:
        nonlocal blocks
        if reps < 2 or noise_mm <= 0 or poses < 1 or validation_poses < 1:
            raise InputError("--reps must be at least 2, --noise-mm positive, --poses and --validation-poses at least 1")
        blocks = parse_estimate(estimate)
        if targets is not None and tool_offset is not None:
            raise InputError("give --tool-offset (one target) or --targets (several), not both")

    arm, table, offsets = _measured_arm(out, robot, tool_offset, errors, error_seed, check, targets)
    doc = evaluate_uncertainty(arm, table, n_poses=poses, reps=reps, noise_mm=noise_mm, seed=seed, validation_poses=validation_poses, estimate=blocks, targets_mm=offsets)
    config = {
        **({} if offsets is None else {"targets_mm": offsets.tolist()}), "robot": arm.source or arm.name,
        "tool_offset_mm": list(arm.tool_offset_mm), "estimate": list(blocks), "errors": errors, "poses": poses, "reps": reps,
        "noise_mm": noise_mm, "seed": seed, "validation_poses": validation_poses,
    }
    lines = [f"{label:40s} observed std {c['observed_std']:.4g}  predicted {c['predicted_std']:.4g}  ratio {c['ratio']:.3f}" for label, c in doc["combinations"].items()]
    lines.append(
        f"predicted / observed std: {doc['ratio_min']:.3f} .. {doc['ratio_max']:.3f} over {len(doc['combinations'])} quantities; "
        f"95 % interval coverage {doc['coverage_95']:.3f}; sigma estimate / true {doc['sigma_ratio']:.3f}; "
        f"held-out mean {doc['held_out_mean_mm']:.4g} mm, predicted {doc['predicted_held_out_mean_mm']:.4g} mm"
    )
    _write_and_report(out, doc, config, lines, quiet)
