"""The seed's Table-3 comparison on a real campaign: the IPA UR10, session B, held out on session A.

Every method of ``calsim compare`` runs on poses of session B with the tracker frame and the
probe's point estimated (``--estimate base,tool``), at the same budget of fitness evaluations.
Each run's arm is then checked on session A, measured two years earlier with the tracker
elsewhere: the arm is kept as fitted and only the base and the tool (9 numbers) are
re-registered on 30 random poses of A, by least squares over those blocks of the same Problem;
the error is measured on the other 11,881 poses. The 50-pose case is also held out on the 1,445
poses of B it did not use (what ``calsim compare --validate`` reports).

    python docs/scripts/compare_ur10.py --poses 50 --runs 10 --out docs/compare-ur10/b50
    python docs/scripts/compare_ur10.py --poses all --runs 3 --out docs/compare-ur10/b1495
    python docs/scripts/compare_ur10.py --poses all --runs 3 --seed 3 --out docs/compare-ur10/b1495-seeds3-5
    python docs/scripts/compare_ur10.py --poses 50 --runs 10 --bound-mm 2 --out docs/compare-ur10/b50-box2
    python docs/scripts/compare_ur10.py --poses 50 --split /tmp/ur10-split   # the files for the CLI
    python docs/scripts/compare_ur10.py --summarise docs/compare-ur10/b50       # the tables of README.md
    python docs/scripts/compare_ur10.py --summarise docs/compare-ur10/b1495 docs/compare-ur10/b1495-seeds3-5

Draws: ``numpy.random.default_rng(--draw-seed).choice`` of 50 of B's 1,495 rows (default seed
0), and of 30 of A's 11,911 with seed --draw-seed + 1. Runs use seeds --seed .. --seed + runs - 1.
Writes into --out: compare.md / compare.json (the ``calsim compare`` files) and held-out-a.json
(per method and run: eq. (1), held-out mean / RMS on B's rest and on A's 11,881, mm).
"""

from __future__ import annotations

import argparse
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import ranksums

from calsim.cli import options
from calsim.optim.idmodels import get_model
from calsim.optim.problem import Problem
from calsim.optim.studies.calibrate_spec import model_bounds
from calsim.optim.studies.compare import compare

DATA = Path(__file__).resolve().parents[2] / "data" / "real" / "ipa-ur10"
URDF = DATA / "nominal" / "ur10_robot.urdf"
SESSION_A = DATA / "Series_A" / "measurements_grid.csv"
SESSION_B = DATA / "Series_B" / "measurements_joint_configurations.csv"
POINTS = "measurement_x,measurement_y,measurement_z"
METHODS = ("pso", "wpso", "bpso", "pso-aco", "pso-acor", "cmaes", "lm")
TOOL_OFFSET = "0,0,93"  # mm along the flange z: the probe point of the registration-only fit (docs/real-data.md), so the
# swarms' +-5 mm tool box holds it; the T-Mac's nominal 109 mm would leave the point 16 mm outside that box
ESTIMATE = ("base", "tool")
REGISTER_POSES = 30  # poses of A the base and tool are re-registered on


def rows(dataset, keep: np.ndarray):
    """The dataset's rows ``keep`` (indices), its other columns dropped with them."""
    return replace(dataset, q_deg=dataset.q_deg[keep], points_mm=dataset.points_mm[keep],
                   sigma_mm=None if dataset.sigma_mm is None else dataset.sigma_mm[keep],
                   pose=None if dataset.pose is None else dataset.pose.subset(keep))


def read(path: Path, robot: str):
    return options.read_measurements(path, robot, options.column_spec(None, POINTS, "mm", "rad", None))


def reregister(arm, x_fit: np.ndarray, n_model: int, fit_a, test_a) -> np.ndarray:
    """(N_test,) errors on ``test_a``, mm, of the arm part of ``x_fit`` after base + tool are fitted on ``fit_a``.

    The arm's n_model entries stay as fitted on B; the 9 frame entries are solved by least squares
    (they start from the prior rigid fit of the nominal arm to ``fit_a``, optim/frames.py).
    """
    problem = Problem.from_dataset(arm, fit_a, estimate=ESTIMATE)
    arm_part = np.asarray(x_fit[:n_model], float)

    def full(z):
        return np.concatenate([arm_part, z])

    sol = least_squares(lambda z: problem.residuals(full(z)), np.zeros(problem.n_params - n_model),
                        jac=lambda z: problem.jacobian(full(z))[:, n_model:], method="lm", xtol=1e-12, ftol=1e-12)
    return problem.for_dataset(test_a).position_errors(full(sol.x))


def rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def write_split(folder: Path, picked: np.ndarray) -> None:
    """B's drawn rows and the rest as CSV files byte for byte as shipped (header kept), with the licence."""
    lines = SESSION_B.read_bytes().splitlines(keepends=True)
    head, body = lines[0], lines[1:]
    chosen = set(picked.tolist())
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"B-{len(picked)}.csv").write_bytes(head + b"".join(body[i] for i in picked))
    (folder / "B-rest.csv").write_bytes(head + b"".join(line for i, line in enumerate(body) if i not in chosen))
    shutil.copy(DATA / "LICENSE.md", folder / "LICENSE.md")


def pooled(folders) -> dict:
    """held-out-a.json of several --out folders of the same case (other seeds), their runs put together."""
    docs = [json.loads((f / "held-out-a.json").read_text()) for f in folders]
    doc = dict(docs[0])
    for other in docs[1:]:
        same = ("poses_b", "draw_seed", "rows_b", "rows_a_registration", "tool_offset_mm_flange")
        if any(other.get(k) != doc.get(k) for k in same) or other.get("bound_mm") != doc.get("bound_mm"):
            raise SystemExit("--summarise: the folders are not the same case (poses, draws, tool offset, box)")
    doc["methods"] = {m: [r for d in docs for r in d["methods"][m]] for m in doc["methods"]}
    doc["seeds"] = sorted(r["seed"] for r in next(iter(doc["methods"].values())))
    return doc


def ranksum_rows(methods: dict, key: str) -> list[str]:
    """Two-sided Wilcoxon rank-sum test of one per-run figure between every pair of methods, as markdown rows."""
    names, out = list(methods), []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ra, rb = [r[key] for r in methods[a]], [r[key] for r in methods[b]]
            stat, p = ranksums(ra, rb)
            out.append(f"| {a} | {b} | {stat:.3f} | {p:.3g} | {a if np.median(ra) < np.median(rb) else b} |")
    return out


def summary(folders) -> str:
    """The tables of docs/compare-ur10/README.md from one or more folders this script wrote (markdown)."""
    doc = pooled(folders)

    def spread(values, digits=3):
        v = np.asarray([x for x in values if x is not None], float)
        return "-" if not v.size else f"{v.mean():.{digits}f} ± {v.std(ddof=1) if v.size > 1 else 0.0:.{digits}f}"

    n = doc["poses_b"]
    nominal = doc["nominal_registration_a"]["rms_mm"]
    lines = [f"{n} poses of B, runs of seeds {', '.join(map(str, doc['seeds']))} per method; "
             f"nominal arm re-registered on A: {nominal:.3f} mm RMS on A's rest.", "",
             "| method | eq.(1) mean ± std, mm | best | worst | per pose, mm | held-out B rest RMS, mm | held-out A RMS, mm | best A | median wall s |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, runs in doc["methods"].items():
        eq1 = [r["eq1_mm"] for r in runs]
        lines.append(f"| {name} | {spread(eq1, 2)} | {min(eq1):.2f} | {max(eq1):.2f} | {np.mean(eq1) / n:.4f} | "
                     f"{spread([r['rest_b_rms_mm'] for r in runs])} | {spread([r['a_rms_mm'] for r in runs])} | "
                     f"{min(r['a_rms_mm'] for r in runs):.3f} | {np.median([r['wall_s'] for r in runs]):.2f} |")
    worse = ", ".join(f"{m} {sum(r['a_rms_mm'] > nominal for r in runs)}/{len(runs)}" for m, runs in doc["methods"].items())
    lines += ["", f"Runs whose A RMS is above the nominal arm's: {worse}."]
    for what, key in (("final eq. (1)", "eq1_mm"), ("held-out A RMS", "a_rms_mm")):
        lines += ["", f"Wilcoxon rank-sum tests of {what} (two-sided):", "", "| a | b | statistic | p | lower median |", "| --- | --- | --- | --- | --- |"]
        lines += ranksum_rows(doc["methods"], key)
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", default="50", help="poses of B to fit: a number (random draw) or 'all'")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="seed of the first run")
    ap.add_argument("--draw-seed", type=int, default=0)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--bound-mm", type=float, help="the swarms' box on length errors, +-mm (default the seed's 0.25), as calsim compare --bound-mm")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--split", type=Path, help="only write B-<poses>.csv / B-rest.csv (the drawn rows, as shipped) and the licence into this folder")
    ap.add_argument("--summarise", type=Path, nargs="+", help="only print the tables of folders --out wrote (one case, runs pooled)")
    args = ap.parse_args()
    if args.summarise is not None:
        print(summary(args.summarise), end="")
        return

    robot = options.robot_choice(str(URDF), "tool0", None)
    session_b = read(SESSION_B, robot)
    arm = options.robot_for_dataset(robot, TOOL_OFFSET, session_b, SESSION_B, "flange")
    if args.poses == "all":
        picked, fit_b, rest_b = np.arange(session_b.n), session_b, None
    else:
        picked = np.sort(np.random.default_rng(args.draw_seed).choice(session_b.n, int(args.poses), replace=False))
        others = np.setdiff1d(np.arange(session_b.n), picked)
        fit_b, rest_b = rows(session_b, picked), rows(session_b, others)
    if args.split is not None:
        write_split(args.split, picked)
        print(f"wrote {args.split}/B-{len(picked)}.csv, B-rest.csv, LICENSE.md")
        return

    session_a = read(SESSION_A, robot)
    on_a = np.sort(np.random.default_rng(args.draw_seed + 1).choice(session_a.n, REGISTER_POSES, replace=False))
    fit_a, test_a = rows(session_a, on_a), rows(session_a, np.setdiff1d(np.arange(session_a.n), on_a))
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    title = f"calsim compare: UR10 session B, {fit_b.n} poses, --estimate base,tool"
    bounds = None if args.bound_mm is None else model_bounds(get_model("dh").build(arm, meta=fit_b.meta), args.bound_mm, None)
    comparison = compare(arm, fit_b, methods=methods, runs=args.runs, seed=args.seed, validation=rest_b, estimate=ESTIMATE, bounds=bounds)
    n_model = Problem.from_dataset(arm, fit_b, estimate=ESTIMATE).n_model

    doc = {"poses_b": int(fit_b.n), "draw_seed": args.draw_seed, "rows_b": picked.tolist() if rest_b is not None else "all",
           "rows_a_registration": on_a.tolist(), "tool_offset_mm_flange": TOOL_OFFSET, "runs": args.runs, "seed": args.seed, "bound_mm": args.bound_mm,
           "nominal_registration_a": {}, "methods": {}}
    nominal = reregister(arm, np.zeros(n_model), n_model, fit_a, test_a)
    doc["nominal_registration_a"] = {"mean_mm": float(nominal.mean()), "rms_mm": rms(nominal)}
    for name, done in comparison.runs.items():
        per_run = []
        for run in done:
            err_a = reregister(arm, run.result.x, n_model, fit_a, test_a)
            per_run.append({"seed": run.seed, "eq1_mm": float(run.result.fun), "eq1_mean_mm": float(run.result.fun / fit_b.n),
                            "rest_b_mean_mm": run.val_mean, "rest_b_rms_mm": run.val_rms,
                            "a_mean_mm": float(err_a.mean()), "a_rms_mm": rms(err_a), "wall_s": float(run.result.wall_s)})
            print(name, per_run[-1], flush=True)
        doc["methods"][name] = per_run
    names = list(doc["methods"])
    doc["ranksums_a_rms"] = []
    for i, a in enumerate(names if args.runs > 1 else ()):
        for b in names[i + 1:]:
            ra, rb = [r["a_rms_mm"] for r in doc["methods"][a]], [r["a_rms_mm"] for r in doc["methods"][b]]
            stat, p = ranksums(ra, rb)
            doc["ranksums_a_rms"].append({"a": a, "b": b, "statistic": float(stat), "p_value": float(p),
                                          "lower_median": a if np.median(ra) < np.median(rb) else b})
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "compare.md").write_text(comparison.markdown(title))
    (args.out / "compare.json").write_text(json.dumps(comparison.record(title).to_json(), indent=2) + "\n")
    (args.out / "held-out-a.json").write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}/compare.md, compare.json, held-out-a.json")


if __name__ == "__main__":
    main()
