"""docs/workflow.md's compensated-AP ratio over seeds: `calsim accuracy --seed S` for S = 0..R-1.

The world and calibration are `calsim accuracy`'s defaults (kr10-paper, realistic errors of seed S,
kr10 compliance with 10 kg, 0.001 deg encoder steps and backlash, joint-frames+compliance, 50
poses, sigma 0.01 mm, LM, ISO 9283 cube, 30 cycles). Per seed: the compensated AP mean, mm, over
three denominators: the predicted held-out error against the measurements (tracker noise in it:
the old figure), the predicted error against the true positions (noise-free) and the measured
noise-free held-out error (validation.truth, the world's joint effects included).

    python docs/scripts/accuracy_seeds.py --seeds 10     # about 4 s of CPU per seed
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from calsim.models.error_sets import make_world
from calsim.models.robot import load_robot
from calsim.optim.studies.accuracy import calibrated_world_test
from calsim.sim.compliance import KR10
from calsim.sim.joint_effects import JointEffects


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    arm = load_robot("kr10-paper")
    effects = JointEffects(0.001, 0.001, replace(KR10, payload_kg=10.0))
    print("| seed | compensated AP mean mm | predicted (with noise) | AP / it | predicted truth | AP / it | held-out truth | AP / it |")
    print("|---|---|---|---|---|---|---|---|")
    ratios = {"noisy": [], "free": [], "truth": []}
    for seed in range(args.seeds):
        doc, _ = calibrated_world_test(arm, make_world("realistic", arm, seed=seed), effects, model="joint-frames+compliance", poses=50, seed=seed)
        ap = doc["sets"]["compensated"]["AP_mean_mm"]
        noisy, free, truth = doc["predicted_held_out_mm"], doc["predicted_held_out_truth_mm"], doc["held_out_truth_mean_mm"]
        for key, value in (("noisy", noisy), ("free", free), ("truth", truth)):
            ratios[key].append(ap / value)
        print(f"| {seed} | {ap:.4f} | {noisy:.4f} | {ap / noisy:.2f} | {free:.4f} | {ap / free:.2f} | {truth:.4f} | {ap / truth:.2f} |", flush=True)
    for key, label in (("noisy", "over the predicted error with noise"), ("free", "over the noise-free predicted error"),
                       ("truth", "over the measured noise-free held-out error")):
        r = np.array(ratios[key])
        print(f"compensated AP {label}: median {np.median(r):.2f}, range {r.min():.2f}-{r.max():.2f} ({len(r)} seeds)")


if __name__ == "__main__":
    main()
