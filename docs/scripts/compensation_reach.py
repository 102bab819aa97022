"""How many reachable position-only targets compensation solves (docs/workflow.md, compensation).

    python docs/scripts/compensation_reach.py runs/jf/result.json --seeds 0-4
    python docs/scripts/compensation_reach.py runs/jf/result.json --seeds 0-4 --solver old_compensation.py

Per seed: 100 targets, the calibrated arm's own positions at joint angles drawn uniformly inside
the joint ranges (so every one is reachable), compensated as one file (``compensate_targets``);
prints the statuses and the largest miss of the ``ok`` rows. ``--solver FILE``: an older
``optim/compensation.py`` (``git show fc13d84:optim/compensation.py > old_compensation.py``), run
one row at a time so a row that raises does not hide the others; raising rows are counted.
"""

import argparse
import collections
import importlib.util

import numpy as np

from calsim.models.calibration_files import read_calibration


def _solver(path):
    if path is None:
        from calsim.optim import compensation

        return compensation
    spec = importlib.util.spec_from_file_location("older_compensation", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("calibration")
    parser.add_argument("--seeds", default="0-4")
    parser.add_argument("--targets", type=int, default=100)
    parser.add_argument("--solver", default=None)
    args = parser.parse_args()
    first, last = (int(v) for v in args.seeds.split("-"))
    arm = read_calibration(args.calibration)
    solver = _solver(args.solver)
    lower, upper = arm.nominal.limits.T
    for seed in range(first, last + 1):
        q = np.random.default_rng(seed).uniform(lower, upper, (args.targets, arm.n_joints))
        points = arm.positions(q)
        if args.solver is None:
            out, _ = solver.compensate_targets(arm, points)
            statuses = collections.Counter(out.status)
            ok = np.array([s == "ok" for s in out.status])
            miss = np.abs(arm.positions(out.q_rad[ok]) - points[ok]).max() if ok.any() else float("nan")
            print(f"seed {seed}: {dict(statuses)}, largest miss of the ok rows {miss:.1e} mm")
            continue
        statuses, raised = collections.Counter(), 0
        for row in points:
            try:
                statuses.update(solver.compensate_targets(arm, row[None])[0].status)
            except np.linalg.LinAlgError:
                raised += 1
        print(f"seed {seed}: {dict(statuses)}, {raised} rows raised LinAlgError")


if __name__ == "__main__":
    main()
