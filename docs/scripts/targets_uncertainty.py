"""Predicted against actual held-out error for three targets per pose (docs/workflow.md).

    python docs/scripts/targets_uncertainty.py

kr10-paper, Table-2 errors, N = 20 poses x 3 targets (a triangle of 100 mm sides), sigma = 0.01 mm,
LM, 300 held-out poses at the same targets; mean over 10 seeds of the held-out error against the
true positions, measured and as result.json's validation.predicted.truth predicts it.
"""

import numpy as np

from calsim.models.error_sets import error_set_rng, make_error_table
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

TRIANGLE = np.array([[0.0, 0.0, 50.0], [100.0, 0.0, 50.0], [50.0, 50.0 * 3**0.5, 50.0]])


def main():
    arm = load_robot("kr10-paper")
    table = make_error_table("table2", 6, rng=error_set_rng(0), length_mm=0.25, angle_rad=0.05)
    predicted, actual, sigma = [], [], []
    for seed in range(10):
        data = simulate(arm, table, 20, noise=IsotropicNoise(0.01), seed=seed, targets_mm=TRIANGLE)
        held_out = simulate(arm, table, 300, noise=IsotropicNoise(0.01), seed=100 + seed, targets_mm=TRIANGLE)
        cal = calibrate(arm, data, method="lm", validation=held_out)
        predicted.append(cal.validation.predicted.truth.mean_mm)
        actual.append(cal.validation.truth.mean_mm)
        sigma.append(cal.record.uncertainty["sigma_mm"])
    print(f"estimated sigma {np.mean(sigma):.5f} mm; held-out mean: predicted {np.mean(predicted):.5f} mm, actual {np.mean(actual):.5f} mm")


if __name__ == "__main__":
    main()
