"""docs/real-data.md's interval check: do the predicted held-out ranges contain the measured error on the TIAGo?

18 fits on the training session, scored on the validation session's point 1: the eight models
of docs/real-data.md's table (registration only = `offsets --fix '*'`, offsets, dh, dh-hayati,
joint-frames, dh+compliance, joint-frames+compliance, joint-frames+gravity) plus joint-frames with
`--ridge auto`'s lambda, each with `--estimate base,tool` and with `--estimate base` (the
marker point then the URDF's tool link), all LM with the marker spread stated as the noise
(`--sigma-column marker_std_mm`), so the misfit test runs. For each: the measured held-out mean
error, the predicted 5-95 % range of it (validation.predicted, sigma-hat) as calsim wrote it
before (unwidened) and now (widened by sigma-hat / sigma under a flagged misfit), and whether
each contains the measurement.

Run from the repository root: ``python docs/scripts/tiago_intervals.py`` (about a minute of CPU).
"""

from __future__ import annotations

from pathlib import Path

import calsim.optim.calibration as calibration
from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim.model_selection import select

DATA = Path("data/real/tiago-mocap")
TRAIN, VALID = DATA / "qualisys_2021-11-30_static_postures.csv", DATA / "qualisys_2021-11-26_static_postures.csv"
MODELS = ("registration", "offsets", "dh", "dh-hayati", "joint-frames", "dh+compliance", "joint-frames+compliance",
          "joint-frames+gravity", "joint-frames --ridge auto")


def main() -> None:
    robot = load_robot(DATA / "tiago_48_schunk.urdf", tip_link="wrist_ft_tool_link")
    columns = Columns.parse(None, "x1,y1,z1", "m", "rad", "marker_std_mm")
    train = read_dataset(TRAIN, robot=robot, columns=columns)
    valid = read_dataset(VALID, robot=robot, columns=columns)
    raw = {}
    widen = calibration.widen_under_misfit

    def keep_raw(validation, misfit):  # the range as the uncertainty gives it, before the misfit widening
        raw["range"] = None if validation is None else validation.predicted.mean_mm_5_95
        return widen(validation, misfit)

    calibration.widen_under_misfit = keep_raw
    print("| estimate | model | misfit sigma-hat/sigma | measured mean mm | predicted | 5-95 % before | in | 5-95 % now | in |")
    print("|---|---|---|---|---|---|---|---|---|")
    before = now = total = 0
    for estimate in (("base", "tool"), ("base",)):
        for label in MODELS:
            model, _, option = label.partition(" --")
            fix, ridge = ("*" if label == "registration" else None), 0.0
            if label == "registration":
                model = "offsets"
            if option == "ridge auto":
                ridge = select(robot, train, models=[model], ridge="auto", estimate=estimate).ridge
            cal = calibration.calibrate(robot, train, method="lm", model=model, estimate=estimate, fix=fix, ridge=ridge, validation=valid)
            v, ratio = cal.validation, cal.record.misfit["sigma_ratio"]
            lo0, hi0 = raw["range"]
            lo1, hi1 = v.predicted.mean_mm_5_95
            in0, in1 = lo0 <= v.mean_mm <= hi0, lo1 <= v.mean_mm <= hi1
            before, now, total = before + in0, now + in1, total + 1
            print(f"| {','.join(estimate)} | {label} | {ratio:.3g} | {v.mean_mm:.3f} | {v.predicted.mean_mm:.3f} | {lo0:.3f}-{hi0:.3f} | "
                  f"{'yes' if in0 else 'no'} | {lo1:.3f}-{hi1:.3f} | {'yes' if in1 else 'no'} |", flush=True)
    print(f"measured held-out mean inside the predicted 5-95 % range: before {before} of {total}, now {now} of {total}")


if __name__ == "__main__":
    main()
