"""The target plate's placement estimated on several targets per pose (docs/workflow.md).

    python docs/scripts/targets_plate.py

kr10-paper, three targets (a triangle of 100 mm sides), LM. First a plate turned by
(0.01, -0.02, 0.015) rad about its centroid and shifted by (0.5, -0.8, 0.3) mm with Table-2 DH
errors, noise-free, 20 poses (seed 1), 50 held-out poses (seed 9); then the `realistic` world of
error seeds 0, 1, 2 (`calsim simulate --errors realistic --error-seed s --seed s --poses 30
--noise-mm 0.01 --targets ...`, held out: seed s + 100, 200 poses, noise-free). Held-out mean
error with the DH model alone and with `--estimate tool`.
"""

import numpy as np

from calsim.models.dataset import Dataset
from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM, error_set_rng, make_error_table, make_world
from calsim.models.robot import load_robot
from calsim.models.transforms import rotation
from calsim.optim.calibration import calibrate
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

TRIANGLE = np.array([[0.0, 0.0, 50.0], [100.0, 0.0, 50.0], [50.0, 50.0 * 3**0.5, 50.0]])


def held_out_means(arm, data, held_out):
    return [calibrate(arm, data, method="lm", validation=held_out, estimate=e).validation.mean_mm for e in ((), ("tool",))]


def main():
    arm = load_robot("kr10-paper")
    table = make_error_table("table2", 6, rng=error_set_rng(0), length_mm=0.25, angle_rad=0.05)
    centre = TRIANGLE.mean(axis=0)
    placed = centre + np.array([0.5, -0.8, 0.3]) + (TRIANGLE - centre) @ rotation(np.array([0.01, -0.02, 0.015])).T
    labelled = lambda d: Dataset(d.q_deg, d.points_mm, {**d.meta, "tool_offsets_mm": TRIANGLE.tolist()})  # the nominal targets
    data = labelled(simulate(arm, table, 20, noise=IsotropicNoise(0.0), seed=1, targets_mm=placed))
    held_out = labelled(simulate(arm, table, 50, noise=IsotropicNoise(0.0), seed=9, targets_mm=placed))
    print("misplaced plate: held-out mean, DH only %.4g mm, plate estimated %.3g mm" % tuple(held_out_means(arm, data, held_out)))
    for s in range(3):
        world = make_world("realistic", arm, seed=s, length_mm=SEED_LENGTH_MM, angle_rad=SEED_ANGLE_RAD)
        data = simulate(world, None, 30, noise=IsotropicNoise(0.01), seed=s, targets_mm=TRIANGLE)
        held_out = simulate(world, None, 200, noise=IsotropicNoise(0.0), seed=s + 100, targets_mm=TRIANGLE)
        print("realistic, error seed %d: held-out mean, DH only %.4f mm, plate estimated %.4f mm" % (s, *held_out_means(arm, data, held_out)))


if __name__ == "__main__":
    main()
