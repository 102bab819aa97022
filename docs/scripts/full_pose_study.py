"""docs/identification.md "Full-pose measurements": do the orientations help the held-out position error?

Data: the IPA UR10 sessions A and B (MIT; README beside them). Session B: fit the dh model + base +
tool (LM) on 400 random rows (split seed s = 0..4), test the positions of the other 1,095. Session A:
B's geometry kept, the base and the tool point re-registered (LM, positions only, 9 parameters) on
30 random rows of A, tested on the other rows; 5 registration draws per split, their mean. The
registration is the same for every geometry, so A compares only what B's fit learnt.

Variants: positions only; full pose weighted by the rows' own sigmas (--sigma-columns); full pose
weighted by stated sigmas (--noise-mm, --orientation-noise-deg), each ``MM:DEG`` argument one variant.
The files are read as calsim reads them; a copy with ',' delimiters and '.' decimals is made in a
temporary folder first, for a reader without decimal commas.

``--within-a``: instead, the same fit and test within session A (400 random rows, the others
tested; A has no sigma columns, so the stated variants only).

    python docs/scripts/full_pose_study.py /path/to/ipa-ur10-lasertracker 0.26:0.03 0.26:0.01
    python docs/scripts/full_pose_study.py /path/to/ipa-ur10-lasertracker 0.26:0.03 0.26:0.01 --within-a --splits 3
"""

from __future__ import annotations

import argparse
import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.orientation_columns import OrientationColumns
from calsim.models.robot import load_robot
from calsim.optim import calibrate
from calsim.optim.problem import Problem

JOINTS = "shoulder_pan_joint,shoulder_lift_joint,elbow_joint,wrist_1_joint,wrist_2_joint,wrist_3_joint"
POINTS = "measurement_x,measurement_y,measurement_z"
ANGLES = "measurement_rx,measurement_ry,measurement_rz"
SIGMAS = "measurement_std_x,measurement_std_y,measurement_std_z,measurement_std_rx,measurement_std_ry,measurement_std_rz"
FIT_ROWS, REGISTER_ROWS = 400, 30


def rows(dataset, keep):
    return replace(dataset, q_deg=dataset.q_deg[keep], points_mm=dataset.points_mm[keep], pose=None if dataset.pose is None else dataset.pose.subset(keep))


def reregistered_rms(robot, session_a, x_b, seed) -> float:
    """RMS held-out position error on A, mm, with B's model part and base + tool point fitted on REGISTER_ROWS rows of A."""
    pick = np.random.default_rng(seed).permutation(session_a.n)
    fit = Problem.from_dataset(robot, rows(session_a, np.sort(pick[:REGISTER_ROWS])), estimate=("base", "tool"))
    x = np.zeros(fit.n_params)
    x[: fit.n_model] = x_b[: fit.n_model]
    blocks = np.arange(fit.n_model, fit.n_params)

    def full(z):
        out = x.copy()
        out[blocks] = z
        return out

    sol = least_squares(lambda z: fit.residuals(full(z)), np.zeros(blocks.size), jac=lambda z: fit.jacobian(full(z))[:, blocks], method="lm")
    test = fit.for_dataset(rows(session_a, np.sort(pick[REGISTER_ROWS:])))
    return float(np.sqrt(np.mean(test.position_errors(full(sol.x)) ** 2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path, help="the ipa-ur10-lasertracker folder")
    parser.add_argument("stated", nargs="*", help="MM:DEG stated sigmas of a full-pose variant")
    parser.add_argument("--splits", type=int, default=5)
    parser.add_argument("--draws", type=int, default=5)
    parser.add_argument("--within-a", action="store_true", help="fit and test within session A")
    args = parser.parse_args()
    robot = load_robot(args.data / "nominal" / "ur10_robot.urdf", tip_link="tool0").with_tool(np.array([0.0, 0.0, 100.0]))
    plain = Columns.parse(JOINTS, POINTS, "mm", "rad")
    variants = {"position only": None, "full pose, row sigmas": OrientationColumns.parse(ANGLES, "XYZ", "deg", SIGMAS)}
    for text in args.stated:
        mm, deg = (float(v) for v in text.split(":"))
        variants[f"full pose, stated {mm:g} mm / {deg:g} deg"] = OrientationColumns.parse(ANGLES, "XYZ", "deg", None, mm, deg)
    with tempfile.TemporaryDirectory() as tmp:
        copies = {}
        for name, rel in (("A", "Series_A/measurements_grid.csv"), ("B", "Series_B/measurements_joint_configurations.csv")):
            copies[name] = Path(tmp) / f"{name}.csv"
            copies[name].write_text((args.data / rel).read_text().replace(",", ".").replace(";", ","))
        session_a = read_dataset(copies["A"], robot=robot, columns=plain)
        if args.within_a:
            variants.pop("full pose, row sigmas")
        fitted = "A" if args.within_a else "B"
        read_b = {name: read_dataset(copies[fitted], robot=robot, columns=plain if o is None else replace(plain, orientation=o)) for name, o in variants.items()}
    print(f"{'variant':36s} {'split':>5s} {fitted + ' held-out mm':>14s} {fitted + ' rot deg':>10s} {'A re-registered mm':>19s}")
    table = {name: [] for name in variants}
    for split in range(args.splits):
        order = np.random.default_rng(split).permutation(read_b["position only"].n)
        fit_rows, test_rows = np.sort(order[:FIT_ROWS]), np.sort(order[FIT_ROWS:])
        for name, data in read_b.items():
            cal = calibrate(robot, rows(data, fit_rows), method="lm", estimate=("base", "tool"), validation=rows(data, test_rows))
            val = cal.record.validation
            a = math.nan if args.within_a else float(np.mean([reregistered_rms(robot, session_a, cal.result.x, 100 + 10 * split + d) for d in range(args.draws)]))
            table[name].append((val.rms_mm, a))
            rot = "" if val.rot_rms_deg is None else f"{val.rot_rms_deg:.4f}"
            print(f"{name:36s} {split:5d} {val.rms_mm:14.4f} {rot:>10s} {a:19.4f}", flush=True)
    print("\nmean over the splits (min-max); A better than positions only in k of the splits")
    reference = np.array(table["position only"])
    for name, values in table.items():
        v = np.array(values)
        wins = int(np.sum(v[:, 1] < reference[:, 1]))
        print(f"{name:36s} {fitted} {v[:, 0].mean():.4f} ({v[:, 0].min():.3f}-{v[:, 0].max():.3f})  A {v[:, 1].mean():.4f} ({v[:, 1].min():.3f}-{v[:, 1].max():.3f})  {wins}/{len(v)}")


if __name__ == "__main__":
    main()
