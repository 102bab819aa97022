"""``calsim poses``: choose an optimal pose set from a candidate pool and write it as a joint-angle CSV.

The pool is ``--from M`` random collision-free poses (the pose stream ``calsim simulate --seed S``
uses, so the first k of the pool are exactly the k random poses ``simulate --poses k --seed S``
would measure) or the poses of a CSV (``--pool``). The selection (optim/pose_selection.py) runs
on the nominal arm's Jacobian; ``--measure`` also measures the chosen poses with the virtual
tracker and writes a measurement CSV that ``calsim calibrate`` reads.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer

from calsim.files import outputs
from calsim.models.dataset import dataset_inputs, dataset_outputs, dataset_texts, sidecar_path
from calsim.files.exceptions import InputError
from calsim.models.robot import DEFAULT_ROBOT

from calsim.models.pose_files import pose_csv_text, read_poses

from . import options
from .app import app
from .defaults import DEFAULT_ERROR_SEED, DEFAULT_MARGIN_DEG, DEFAULT_POOL, ERROR_SEED_HELP
from .defaults import POSE_CRITERIA as CRITERIA

if TYPE_CHECKING:
    from calsim.optim.pose_selection import Selection


@app.command("poses")
def poses(
    out: Annotated[Path, typer.Option("--out", help="Joint-angle CSV to write (q1_deg..qN_deg), report in <stem>.json.")],
    select: Annotated[int, typer.Option("--select", help="Number of poses to choose.")] = 20,
    pool_size: Annotated[Optional[int], typer.Option("--from", help=f"Random candidate poses (default {DEFAULT_POOL}).")] = None,
    pool: Annotated[Optional[Path], typer.Option("--pool", help="Take the candidates from this joint-angle or measurement CSV.")] = None,
    criterion: Annotated[str, typer.Option(help="d, o1 (same poses as d), o3, o4 or i (pool-average prediction variance).")] = "d",
    robot: Annotated[str, typer.Option(help="Preset, robot TOML or URDF file (with --tip-link).")] = DEFAULT_ROBOT,
    tip_link: options.TipLinkOpt = None,
    base_link: options.BaseLinkOpt = None,
    seed: Annotated[int, typer.Option(help="Seed of the random pool (and of --measure's noise).")] = 0,
    tool_offset: Annotated[Optional[str], typer.Option(help="Target in the flange frame 'x,y,z' mm.")] = None,
    estimate: Annotated[Optional[str], typer.Option(help="Choose for a model that also estimates these frames: base, tool, base,tool.")] = None,
    model: Annotated[Optional[str], typer.Option(help="Choose for this identification model (calsim models; default dh, the seed's 4J errors).")] = None,
    margin_deg: Annotated[float, typer.Option(help="Random pool: keep joints this far inside their limits.")] = DEFAULT_MARGIN_DEG,
    measure: Annotated[Optional[Path], typer.Option(help="Also measure the chosen poses; write this measurement CSV.")] = None,
    errors: Annotated[str, typer.Option(help="--measure: error set table2, zero or random.")] = "table2",
    error_seed: Annotated[int, typer.Option(help="--measure: " + ERROR_SEED_HELP)] = DEFAULT_ERROR_SEED,
    noise_mm: Annotated[Optional[float], typer.Option(help="--measure: " + options.NOISE_HELP)] = None,
    noise_model: Annotated[Optional[str], typer.Option(help="--measure: isotropic (with --noise-mm) or tracker (the default without it).")] = None,
) -> None:
    """Choose an optimal pose set (greedy D-optimal start + Fedorov exchange) from a candidate pool."""
    options.check_ranges(locals())
    robot = options.robot_choice(robot, tip_link, base_link)
    from calsim.optim.frames import parse_estimate  # numba, scipy, MuJoCo: imported when the command runs
    from calsim.optim.pose_selection import check_work, choose
    from calsim.sim.campaign import candidate_pool, simulate

    if criterion not in CRITERIA:
        raise InputError(f"unknown criterion {criterion!r}; choose from {', '.join(CRITERIA)}")
    if pool is not None and pool_size is not None:
        raise InputError("give either --from N (random candidates) or --pool CSV, not both")
    blocks = parse_estimate(estimate)
    if model is not None:
        from calsim.optim.idmodels import get_model

        model = get_model(model).name  # an unknown name is one line before any work
    arm = options.robot_with_tool(robot, tool_offset)
    from calsim.models.pool_rows import rows_path, selected_rows_text

    outputs.check_outputs(
        dataset_outputs("--out", out) + (dataset_outputs("--measure", measure) if measure is not None else [])
        + (dataset_outputs("--out", rows_path(out)) if pool is not None else []),
        dataset_inputs("--pool", pool) + options.robot_inputs(robot),
    )
    if measure is not None:  # reject bad measurement options before any work
        table = options.error_table(errors, arm, error_seed, None, None)
        noise = options.noise_model(noise_model, noise_mm)
    size = DEFAULT_POOL if pool_size is None else pool_size
    if pool is None and select <= size:  # the random pool's size is known: refuse an over-large selection before sampling it
        check_work(select, size, "candidate")
    if pool is not None:
        pool_deg, source = read_poses(pool, arm.n_joints, arm.joint_units), {"file": str(pool)}
    else:
        n = DEFAULT_POOL if pool_size is None else pool_size
        pool_deg, source = candidate_pool(arm, n, seed, margin_deg), {"random": n, "seed": seed, "margin_deg": margin_deg}
    chosen, sel, baseline = choose(arm, pool_deg, select, criterion, blocks, model)
    report = {
        "robot": arm.source or arm.name,
        "tool_offset_mm": list(arm.tool_offset_mm),
        "model": model or "dh",
        "estimate": list(blocks),
        "pool": {**source, "n": len(pool_deg)},
        "selection": sel.to_dict(),
        "first_k_of_pool": baseline,
    }
    files = {out: pose_csv_text(chosen, arm.joint_units), sidecar_path(out): json.dumps(report, indent=2) + "\n"}
    if pool is not None:  # the chosen rows with every column of the pool file (and its sidecar), to calibrate on as measured
        files[rows_path(out)] = selected_rows_text(pool, sel.indices)
        if sidecar_path(pool).is_file():
            files[sidecar_path(rows_path(out))] = sidecar_path(pool).read_bytes()
    if measure is not None:
        data = simulate(arm, table, len(chosen), noise=noise, seed=seed, q_deg=chosen, extra_meta={"error_set": errors, "poses": str(out)})
        files.update(dataset_texts(measure, data))
    outputs.write_files(files)
    typer.echo(_describe(sel, baseline, len(pool_deg)))
    typer.echo(f"wrote {out} (+ {sidecar_path(out).name})" + (f" and {measure} (+ {sidecar_path(measure).name})" if measure else "")
               + (f"; the chosen rows of {pool.name} in {rows_path(out).name}" if pool is not None else ""))


def _describe(sel: Selection, baseline: dict, pool_n: int) -> str:
    crit = sel.indices_all
    names = {"d": "log det", "o1": "O1", "o3": "O3", "o4": "O4"}
    rows = "  ".join(f"{names[k]} {crit[k]:.4g} (first {len(sel.indices)} of pool: {baseline[k]:.4g})" for k in names)
    lines = [
        f"selected {len(sel.indices)} of {pool_n} poses by criterion {sel.criterion}: {sel.swaps} exchanges in {sel.passes} passes",
        f"rank {sel.set_rank} of the pool's {sel.rank} identifiable quantities",
        rows,
    ]
    if sel.not_identifiable:
        lines.append(f"not identifiable from this pool: {' '.join(sel.not_identifiable)}")
    return "\n".join(lines)
