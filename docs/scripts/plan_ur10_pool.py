"""Planned against random subsets of a real pool: UR10 series B rows chosen by `calsim poses --pool`, judged on series A.

    python docs/scripts/plan_ur10_pool.py DATA_DIR WORK_DIR [SIZE ...]      (default sizes 30 60)

DATA_DIR: the IPA UR10 laser-tracker data (its README: sessions A and B only; licence MIT, kept
with any copy). WORK_DIR gets the converted copies (A.csv, B.csv: q in degrees, the T-Mac point in
the tracker frame, mm; the data's decimal commas read here) and LICENSE.md beside them.

For each SIZE: ``calsim poses --pool B.csv --select SIZE --criterion i --model dh --estimate
base,tool`` writes planB<SIZE>_rows.csv (the chosen rows, every column); the rows are calibrated
with LM (dh + base + tool, the probe's nominal point 93 mm along flange z), then judged on A: the
base and tool are re-registered (least squares, geometry held) on 30 random rows of A and the mean
error is taken on the other 11,881; five such registration draws, the median reported. Five
random subsets of B of the same size are judged the same way. This script stands in until the
project's UR10 reader and ``calsim register`` exist; it uses calsim's library and scipy only.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from calsim.models.dataset import Dataset, read_dataset
from calsim.models.robot import load_robot
from calsim.optim.calibration import calibrate
from calsim.optim.problem import Problem

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
SERIES = {"A": "Series_A/measurements_grid.csv", "B": "Series_B/measurements_joint_configurations.csv"}
TOOL = "0,0,93"  # the probe's point along flange z, mm (the data's README: the fits put it about 93 mm out)
REGISTRATION_ROWS, DRAWS, RANDOM_SETS = 30, 5, 5


def convert(data: Path, work: Path) -> None:
    for name, path in SERIES.items():
        with (data / path).open(newline="") as fh:
            rows = list(csv.reader(fh, delimiter=";"))
        head = rows[0]
        num = lambda r, c: float(r[head.index(c)].replace(",", "."))  # noqa: E731  decimal commas
        lines = ["q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm"]
        for r in rows[1:]:
            values = [float(np.degrees(num(r, j))) for j in JOINTS] + [num(r, f"measurement_{a}") for a in "xyz"]
            lines.append(",".join(repr(v) for v in values))
        (work / f"{name}.csv").write_text("\n".join(lines) + "\n")
    shutil.copy(data / "LICENSE.md", work / "LICENSE.md")


def subset(d: Dataset, idx) -> Dataset:
    return Dataset(d.q_deg[idx], d.points_mm[idx], dict(d.meta))


def judged_on_a(arm, b: Dataset, a: Dataset, rows, draws) -> float:
    """Median over the registration draws of the mean error on A's other rows, mm."""
    x = np.asarray(calibrate(arm, subset(b, rows), method="lm", model="dh", estimate=("base", "tool")).x, float)
    means = []
    for reg in draws:
        fit_on = Problem.from_dataset(arm, subset(a, reg), model="dh", estimate=("base", "tool"))
        n = fit_on.n_model
        frames = least_squares(lambda f: fit_on.residuals(np.concatenate([x[:n], f])), np.zeros(fit_on.n_params - n), method="lm").x
        rest = np.setdiff1d(np.arange(a.n), reg)
        held = fit_on.for_dataset(subset(a, rest))  # the registration prior of the fit, the rows of the rest
        means.append(float(np.mean(held.position_errors(np.concatenate([x[:n], frames])))))
    return float(np.median(means))


def main(data: Path, work: Path, sizes: list[int]) -> None:
    work.mkdir(parents=True, exist_ok=True)
    convert(data, work)
    urdf = data / "nominal" / "ur10_robot.urdf"
    arm = load_robot(f"{urdf}#tip=tool0").with_tool([float(v) for v in TOOL.split(",")])
    a, b = read_dataset(work / "A.csv"), read_dataset(work / "B.csv")
    rng = np.random.default_rng(20261225)
    draws = [np.sort(rng.choice(a.n, REGISTRATION_ROWS, replace=False)) for _ in range(DRAWS)]
    index = {tuple(r): i for i, r in enumerate(np.column_stack([b.q_deg, b.points_mm]))}
    for size in sizes:
        out = work / f"planB{size}.csv"
        subprocess.run(["calsim", "poses", "--pool", str(work / "B.csv"), "--select", str(size), "--criterion", "i", "--model", "dh",
                        "--estimate", "base,tool", "--robot", str(urdf), "--tip-link", "tool0", "--tool-offset", TOOL, "--out", str(out)],
                       check=True, capture_output=True)
        kept = np.loadtxt(work / f"planB{size}_rows.csv", delimiter=",", skiprows=1, ndmin=2)
        planned = judged_on_a(arm, b, a, np.array([index[tuple(r)] for r in kept]), draws)
        pick = np.random.default_rng(size)
        randoms = [judged_on_a(arm, b, a, np.sort(pick.choice(b.n, size, replace=False)), draws) for _ in range(RANDOM_SETS)]
        print(f"{size} rows of B: planned {planned:.4f} mm on A; random {' '.join(f'{v:.4f}' for v in randoms)}, median {np.median(randoms):.4f}", flush=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]), [int(v) for v in sys.argv[3:]] or [30, 60])
