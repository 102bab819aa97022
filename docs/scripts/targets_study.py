"""One target per pose against three (a triangle of 100 mm sides) at equal pose count (docs/workflow.md).

    python docs/scripts/targets_study.py --seeds 10 --poses 20,50

kr10-paper with the seed's Table-2 errors, isotropic noise sigma = 0.01 mm per measured point,
LM. Every calibration is validated on the same 500 held-out poses measured at the three
triangle targets and at an unseen tool point (-40, 60, 150) mm; the figure is the mean error
against the true positions (no held-out noise). Prints the rank (identifiable parameters) and the
median over seeds of the held-out means.
"""

import argparse

import numpy as np

from calsim.models.dataset import Dataset
from calsim.models.error_sets import error_set_rng, make_error_table
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

TRIANGLE = np.array([[0.0, 0.0, 50.0], [100.0, 0.0, 50.0], [50.0, 50.0 * 3**0.5, 50.0]])
UNSEEN = np.array([-40.0, 60.0, 150.0])
CASES = {  # name -> (targets measured at every pose, identification poses factor)
    "1 target, flange centre (0, 0, 0)": (np.zeros((1, 3)), 1),
    "1 target, triangle centroid (50, 28.9, 50)": (TRIANGLE.mean(axis=0, keepdims=True), 1),
    "3 targets, triangle of 100 mm sides": (TRIANGLE, 1),
    "1 target at the centroid, 3x the poses (equal measurement count)": (TRIANGLE.mean(axis=0, keepdims=True), 3),
}


def at_own_target(ds: Dataset) -> Dataset:
    """A one-target held-out set whose rows carry their target (tool_offsets_mm), so it validates any model."""
    meta = {k: v for k, v in ds.meta.items() if k != "tool_offset_mm"}
    return Dataset(ds.q_deg, ds.points_mm, {**meta, "tool_offsets_mm": [ds.meta["tool_offset_mm"]]})


def campaign(arm, table, n, targets, seed, noise):
    if len(targets) == 1:
        return simulate(arm.with_tool(targets[0]), table, n, noise=noise, seed=seed)
    return simulate(arm, table, n, noise=noise, seed=seed, targets_mm=targets)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--poses", default="20,50")
    args = parser.parse_args()
    arm = load_robot("kr10-paper")
    table = make_error_table("table2", 6, rng=error_set_rng(0), length_mm=0.25, angle_rad=0.05)
    noise = IsotropicNoise(0.01)
    print("| poses N | case | rank | held-out mean at the 3 targets, mm | at an unseen tool point, mm |")
    print("| --- | --- | --- | --- | --- |")
    for n in (int(v) for v in args.poses.split(",")):
        for name, (targets, factor) in CASES.items():
            ranks, tri, unseen = [], [], []
            for seed in range(args.seeds):
                held_tri = simulate(arm, table, 500, noise=IsotropicNoise(0.0), seed=10_000 + seed, targets_mm=TRIANGLE)
                held_unseen = at_own_target(simulate(arm.with_tool(UNSEEN), table, 500, noise=IsotropicNoise(0.0), seed=10_000 + seed))
                data = campaign(arm, table, n * factor, targets, seed, noise)
                nominal = arm.with_tool(targets[0]) if len(targets) == 1 else arm
                cal = calibrate(nominal, data, method="lm", validation=held_tri)
                ranks.append(cal.identifiability.rank)
                tri.append(cal.validation.mean_mm)
                other = calibrate(nominal, data, method="lm", validation=held_unseen)
                unseen.append(other.validation.mean_mm)
            rank = ranks[0] if len(set(ranks)) == 1 else f"{min(ranks)}-{max(ranks)}"
            print(f"| {n * factor} | {name} | {rank} | {np.median(tri):.5f} | {np.median(unseen):.5f} |", flush=True)


if __name__ == "__main__":
    main()
