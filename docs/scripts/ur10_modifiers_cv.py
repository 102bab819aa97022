"""docs/models.md, "UR10 sessions": do +harmonics and +thermal help on the real laser-tracker data?

    python docs/scripts/ur10_modifiers_cv.py DATA_DIR B dh,dh+thermal,dh+harmonics,dh+harmonics+thermal 1,2,3
    python docs/scripts/ur10_modifiers_cv.py DATA_DIR A dh,dh+thermal,dh+harmonics,dh+harmonics+thermal 1,2,3
    python docs/scripts/ur10_modifiers_cv.py DATA_DIR B dh,dh+thermal 0          # seed 0: the first 400 rows in time

DATA_DIR: the ipa-ur10-lasertracker folder (Series_A/, Series_B/, nominal/ur10_robot.urdf). Its
`;`-separated, decimal-comma files are converted to a `,` / `.` copy in a temporary folder first
(the reader may read them as they are by now; the numbers are the same). Each seed deals a random
400 rows to fitting (LM, base and tool frames estimated, the URDF's tool0 as flange) and tests on
the rest; one JSON line per (seed, model): fit and held-out RMS, mm, and alpha with its standard
deviation for the thermal models.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.columns import Columns
from calsim.models.dataset import Dataset, read_dataset
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate

FILES = {"A": "Series_A/measurements_grid.csv", "B": "Series_B/measurements_joint_configurations.csv"}
COLUMNS = Columns(points=(("measurement_x", "measurement_y", "measurement_z"),), units="mm", angle_units="rad", temperature="measurement_temperature")
N_FIT = 400


def _rows(data: Dataset, idx) -> Dataset:
    return Dataset(data.q_deg[idx], data.points_mm[idx], data.meta, temperature_c=data.temperature_c[idx], columns=data.columns)


def main(folder: str, session: str, models: str, seeds: str) -> None:
    folder = Path(folder)
    robot = load_robot(folder / "nominal" / "ur10_robot.urdf", tip_link="tool0")
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / f"{session}.csv"
        copy.write_text((folder / FILES[session]).read_text().replace(",", ".").replace(";", ","))
        data = read_dataset(copy, robot=robot, columns=COLUMNS)
    for seed in (int(s) for s in seeds.split(",")):
        order = np.random.default_rng(seed).permutation(data.n) if seed else np.arange(data.n)
        fit, test = _rows(data, np.sort(order[:N_FIT])), _rows(data, np.sort(order[N_FIT:]))
        for name in models.split(","):
            line = {"session": session, "seed": seed, "model": name}
            try:
                cal = calibrate(robot, fit, method="lm", model=name, estimate=("base", "tool"), validation=test, noise_mm=0.03)
            except InputError as exc:
                print(json.dumps({**line, "refused": str(exc)}), flush=True)
                continue
            line.update(fit_rms_mm=round(cal.record.rms_mm, 4), held_out_rms_mm=round(cal.record.validation.rms_mm, 4), n_test=cal.record.validation.n)
            alpha = cal.record.uncertainty["parameters"].get("alpha_ppm_per_k")
            if alpha is not None:
                line.update(alpha_ppm_per_k=round(alpha["estimate"], 1), alpha_std=round(alpha["std"], 1))
            print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:5])
