"""Held-out error with and without gross errors, per method (docs/workflow.md, "Outliers").

    python docs/scripts/outliers_study.py --seeds 10 --methods lm,lm-robust,pso,pso-aco

kr10-paper with the seed's Table-2 errors, N = 50 identification poses, isotropic noise
sigma = 0.01 mm, 5 % of the poses displaced by 2-5 mm (sim/outliers.py), 500 clean held-out
poses. Prints, per method, the median over seeds of the held-out mean error against the true
positions on clean and on outlier data, and their ratio to LM's clean floor.
"""

import argparse

import numpy as np

from calsim.models.error_sets import error_set_rng, make_error_table
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.sim.noise import IsotropicNoise
from calsim.sim.outliers import GrossErrors
from calsim.sim.campaign import simulate


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--methods", default="lm,lm-robust,pso,pso-aco")
    parser.add_argument("--poses", type=int, default=50)
    parser.add_argument("--outliers", default="0.05:2-5")
    args = parser.parse_args()
    arm = load_robot("kr10-paper")
    table = make_error_table("table2", 6, rng=error_set_rng(0), length_mm=0.25, angle_rad=0.05)
    noise, gross = IsotropicNoise(0.01), GrossErrors.parse(args.outliers)
    methods = args.methods.split(",")
    truth = {(m, kind): [] for m in methods for kind in ("clean", "outliers")}
    discounted = []
    for seed in range(args.seeds):
        held_out = simulate(arm, table, 500, noise=noise, seed=10_000 + seed)
        data = {
            "clean": simulate(arm, table, args.poses, noise=noise, seed=seed),
            "outliers": simulate(arm, table, args.poses, noise=noise, seed=seed, outliers=gross),
        }
        for m in methods:
            for kind, ds in data.items():
                cal = calibrate(arm, ds, method=m, seed=seed, validation=held_out)
                truth[m, kind].append(cal.validation.truth.mean_mm)
                if m == "lm-robust" and kind == "outliers":
                    discounted.append(cal.record.robust["discounted"] == ds.meta["outliers"]["rows"])
        print(f"seed {seed} done", flush=True)
    floor = float(np.median(truth["lm", "clean"])) if "lm" in methods else float("nan")
    print(f"clean floor (lm, median of {args.seeds} seeds): {floor:.5f} mm")
    print("| method | clean: held-out mean mm | ratio | outliers: held-out mean mm | ratio |")
    print("| --- | --- | --- | --- | --- |")
    for m in methods:
        c, o = float(np.median(truth[m, "clean"])), float(np.median(truth[m, "outliers"]))
        print(f"| {m} | {c:.5f} | {c / floor:.2f} | {o:.5f} | {o / floor:.2f} |")
    if discounted:
        print(f"lm-robust discounted exactly the outlier rows in {sum(discounted)} of {len(discounted)} seeds")


if __name__ == "__main__":
    main()
