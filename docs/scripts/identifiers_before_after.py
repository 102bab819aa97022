"""Same-environment before/after check of every registered identifier (docs/identification.md, "Extension points").

    python docs/scripts/identifiers_before_after.py record before.pkl   # on the tree before a change
    python docs/scripts/identifiers_before_after.py check before.pkl    # after it: every difference listed

Runs every method of the registry on the shipped Table-2 case (data/table2-n20.csv) for seeds 0
and 1 at budgets 200 and 216 (a swarm / GA / GWO and a DE starting population exactly: no
iteration), 250 (one partial iteration), 2,000 and 3,001, at 40,000 for seed 0 (or ``--quick``
to skip those), and the population methods on reduced configurations without a budget. It keeps
x, the fitness, every history array, nfev, nit, the status, the configuration and the callback's
calls; ``check`` compares them bit for bit (made in one environment: no tolerance). A budget a
method refuses is recorded as its error message.
"""

from __future__ import annotations

import json
import pickle
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim.problem import Problem
from calsim.optim.registry import METHODS, Swarm

DATA = Path(__file__).resolve().parents[2] / "data" / "table2-n20.csv"
BUDGETS = (200, 216, 250, 2_000, 3_001)
REDUCED = {  # budget=None: the configured iterations, on small configurations
    "ga": dict(population=30, generations=12), "gwo": dict(wolves=30, iterations=12), "de": dict(popsize=2, maxiter=12), "sa": dict(maxfun=2_500),
}


def outcome(identifier, problem, name, seed, budget) -> dict:
    calls = []
    try:
        r = identifier.solve(problem, rng=np.random.default_rng(seed), callback=lambda i, b: calls.append((i, b)), method=name, budget=budget)
    except Exception as error:  # a refused budget is part of the behaviour
        return {"error": f"{type(error).__name__}: {error}"}
    h = r.history
    return {
        "method": r.method, "x": r.x, "fun": r.fun, "nfev": r.nfev, "nit": r.nit, "status": r.status.name, "identified": r.identified,
        "config": json.dumps(r.config, sort_keys=True, default=repr), "robust": r.robust, "best": h.best, "mean": h.mean,
        "pheromone": h.pheromone, "diversity": h.diversity, "best_x": h.best_x, "history_nfev": h.nfev, "calls": calls,
    }


def outcomes(quick: bool) -> dict:
    problem = Problem.from_dataset(load_robot("kr10-paper"), read_dataset(DATA))
    out = {}
    for name, entry in METHODS.items():
        for seed in (0, 1):
            for budget in BUDGETS + (() if quick or seed else (40_000,)):
                out[name, seed, budget] = outcome(entry.identifier, problem, name, seed, budget)
        ident = entry.identifier
        if isinstance(ident, Swarm):
            reduced = Swarm(replace(ident.config, particles=30, iterations=12))
        elif name in REDUCED:
            reduced = replace(ident, **REDUCED[name])
        else:
            continue
        for seed in (0, 1):
            out[name, seed, None] = outcome(reduced, problem, name, seed, None)
    return out


def same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    return a == b


def main(argv: list[str]) -> None:
    mode, path, quick = argv[0], Path(argv[1]), "--quick" in argv
    now = outcomes(quick)
    if mode == "record":
        path.write_bytes(pickle.dumps(now))
        print(f"recorded {len(now)} runs in {path}")
        return
    before = pickle.loads(path.read_bytes())
    differences = [(key, field) for key in before for field in before[key] if key not in now or not same(before[key][field], now[key].get(field))]
    for key, field in differences:
        print("differs:", key, field)
    print(f"checked {len(before)} runs: {len(differences)} differences")


if __name__ == "__main__":
    main(sys.argv[1:])
