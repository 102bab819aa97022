"""docs/models.md's --model auto check: the lowest CV score against the one-standard-error rule.

Worlds: 16 per N (N = 15, 30, 50 identification poses), 48 in all, world k of kind
random (DH errors of error seed k) / realistic (docs/world.md, error seed k) / realistic with
the kr10 joint compliance and its 10 kg payload, in turn. Identification: sigma 0.01 mm
isotropic, poses and noise seeded by k; held out: 200 noise-free poses (seed 10000 + k, the
world's effects included). Every model `select` scores is fitted at its chosen ridge
(RidgeLeastSquares, as calibrate's lm) and its held-out mean error taken against the truth;
"best" is the lowest of those. A choice "hits" when its held-out error is within 1.1x of
the best model's. Counted for the lowest CV score (the rule before) and for the simplest
model within one standard error of it (optim/model_selection.py, the rule now).

    python docs/scripts/model_auto_study.py                 # ~20 min on a shared 2-core machine
    python docs/scripts/model_auto_study.py --per-n 2       # the quick look
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot
from calsim.optim.idmodels import get_model
from calsim.optim.model_selection import select
from calsim.optim.problem import Problem
from calsim.optim.ridge import RidgeLeastSquares
from calsim.sim.campaign import simulate
from calsim.sim.compliance import KR10
from calsim.sim.joint_effects import JointEffects
from calsim.sim.noise import IsotropicNoise

SIGMA_MM = 0.01
HELD_OUT = 200
KINDS = ("random", "realistic", "realistic+kr10")
HIT = 1.1


def world_case(robot, k: int, n: int):
    """(kind, identification set, noise-free held-out set) of world k with n identification poses."""
    kind = KINDS[k % len(KINDS)]
    world = make_world(kind.split("+")[0], robot, seed=k)
    effects = JointEffects(compliance=KR10) if kind.endswith("+kr10") else None
    ident = simulate(world, None, n, noise=IsotropicNoise(SIGMA_MM), seed=k, effects=effects)
    held = simulate(world, None, HELD_OUT, noise=IsotropicNoise(0.0), seed=10000 + k, effects=effects)
    return kind, ident, held


def held_out_errors(robot, ident, held, selection) -> dict[str, float]:
    """Held-out mean error, mm, of every scored model fitted at its own ridge."""
    out = {}
    for row in selection.rows:
        if row.cv_rms_mm is None:
            continue
        model = get_model(row.model).build(robot, meta=ident.meta)
        problem = Problem.from_dataset(robot, ident, model=model)
        x = RidgeLeastSquares(float(row.ridge)).solve(problem).x
        out[row.model] = float(np.mean(np.linalg.norm(problem.for_dataset(held).predict(x) - held.points_mm, axis=1)))
    return out


def study_world(robot, k: int, n: int) -> dict:
    kind, ident, held = world_case(robot, k, n)
    selection = select(robot, ident)
    errors = held_out_errors(robot, ident, held, selection)
    best = min(errors, key=errors.get)
    rank = {r.model: r.identifiable for r in selection.rows}
    case = {"k": k, "n": n, "kind": kind, "best": best, "best_mm": errors[best]}
    for rule, chosen in (("lowest_cv", selection.lowest), ("one_se", selection.winner)):
        ratio = errors[chosen] / errors[best]
        case[rule] = {"model": chosen, "ratio": ratio, "hit": ratio <= HIT, "richer": rank[chosen] > rank[best]}
    return case


def summary(cases: list[dict]) -> list[str]:
    lines = []
    for rule in ("lowest_cv", "one_se"):
        for n in sorted({c["n"] for c in cases}) + [None]:
            some = [c for c in cases if n is None or c["n"] == n]
            hits = sum(c[rule]["hit"] for c in some)
            richer = sum(not c[rule]["hit"] and c[rule]["richer"] for c in some)
            worst = max(c[rule]["ratio"] for c in some)
            label = "all" if n is None else f"N = {n}"
            lines.append(f"{rule:9s} {label:7s} within {HIT}x of the best: {hits} / {len(some)}; misses on a richer model: "
                         f"{richer} of {len(some) - hits}; worst {worst:.2f}x")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-n", type=int, default=16, help="worlds per N")
    parser.add_argument("--ns", default="15,30,50", help="identification pose counts")
    parser.add_argument("--out", help="JSON file of every case")
    args = parser.parse_args()
    robot = load_robot("kr10-paper")
    cases = []
    for i, n in enumerate(int(v) for v in args.ns.split(",")):
        for w in range(args.per_n):
            case = study_world(robot, i * args.per_n + w, n)
            cases.append(case)
            print(json.dumps(case), flush=True)
    print("\n".join(summary(cases)))
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"cases": cases, "summary": summary(cases)}, f, indent=1)


if __name__ == "__main__":
    main()
