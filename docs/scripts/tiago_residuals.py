"""What the TIAGo arm's held-out residual looks like after calibration (docs/real-data.md).

Fits, on the training session only, the geometric model ``joint-frames`` and the model
``--model auto`` picks (5-fold CV: ``joint-frames+compliance`` with a ridge), both with the base
and marker estimated, and breaks the validation session's residual down per axis, per posture
(repeated training posture / new posture / outside the training joint ranges) and against the
shoulder's gravity torque from the URDF's inertials. Prints the figures and writes the plot
``docs/img/tiago-residuals.png``.

Run from the repository root: ``python docs/scripts/tiago_residuals.py`` (needs matplotlib, which
calsim itself does not).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.masses import gravity_torque, mass_model
from calsim.models.robot import load_robot
from calsim.optim import calibrate
from calsim.optim.model_selection import select

DATA = Path("data/real/tiago-mocap")
TRAIN, VALID = DATA / "qualisys_2021-11-30_static_postures.csv", DATA / "qualisys_2021-11-26_static_postures.csv"
OUT = Path("docs/img/tiago-residuals.png")
SAME_RAD = 0.01  # a validation posture within 10 mrad (and 1 mm of torso) of a training one repeats it


def main() -> None:
    robot = load_robot(DATA / "tiago_48_schunk.urdf", tip_link="wrist_ft_tool_link")
    columns = Columns.parse(None, "x1,y1,z1", "m", "rad", None)
    train = read_dataset(TRAIN, robot=robot, columns=columns)
    valid = read_dataset(VALID, robot=robot, columns=columns)
    blocks = ("base", "tool")
    chosen = select(robot, train, folds=5, ridge="auto", estimate=blocks)
    fits = {
        "joint-frames": calibrate(robot, train, method="lm", model="joint-frames", estimate=blocks, validation=valid),
        f"{chosen.winner}, ridge {chosen.ridge:g} (--model auto)": calibrate(
            robot, train, method="lm", model=chosen.winner, estimate=blocks, validation=valid, ridge=chosen.ridge
        ),
    }
    q_train, q_valid = train.q, valid.q
    gap = np.abs(q_valid[:, None, :] - q_train[None, :, :])
    gap[:, :, robot.prismatic] /= 1000.0  # torso mm -> m, compared like rad
    repeated = gap.max(axis=2).min(axis=1) < SAME_RAD
    lo, hi = q_train.min(axis=0), q_train.max(axis=0)
    outside = np.any((q_valid < lo - 1e-9) | (q_valid > hi + 1e-9), axis=1)
    kind = np.where(repeated, "repeated", np.where(outside, "outside", "new"))
    shoulder = gravity_torque(robot, mass_model(robot), q_valid)[:, 2]  # arm_2_joint, N m
    print(f"validation postures: {int(repeated.sum())} repeated, {int((kind == 'new').sum())} new, {int(outside.sum() - (outside & repeated).sum())} outside the training ranges")
    residuals = {}
    for name, cal in fits.items():
        res = cal.predict(valid.q_deg) - valid.points_mm  # (N, 3) mm
        residuals[name] = res
        norm = np.linalg.norm(res, axis=1)
        per_axis = np.sqrt(np.mean(res**2, axis=0))
        print(f"{name}: validation rms {np.sqrt(np.mean(norm**2)):.3f} mm; per axis x {per_axis[0]:.3f} y {per_axis[1]:.3f} z {per_axis[2]:.3f} mm")
        for k in ("repeated", "new", "outside"):
            pick = kind == k
            print(f"  {k:9s} {int(pick.sum()):3d} postures  rms {np.sqrt(np.mean(norm[pick] ** 2)):.3f} mm  max {norm[pick].max():.3f} mm")
        print(f"  correlation of |residual| with the shoulder torque |g2|: {np.corrcoef(norm, np.abs(shoulder))[0, 1]:.2f}")
    _plot(residuals, kind, shoulder)


def _plot(residuals: dict, kind: np.ndarray, shoulder: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    colours = {"repeated": "tab:green", "new": "tab:blue", "outside": "tab:red"}
    names = list(residuals)
    width = 0.38
    for j, name in enumerate(names):
        per_axis = np.sqrt(np.mean(residuals[name] ** 2, axis=0))
        axes[0].bar(np.arange(3) + (j - 0.5) * width, per_axis, width, label=name)
    axes[0].set_xticks(range(3), ["x", "y", "z"])
    axes[0].set_ylabel("validation RMS per axis, mm")
    axes[0].set_title("residual per measurement axis")
    axes[0].legend(fontsize=8)
    geometric, best = (np.linalg.norm(residuals[n], axis=1) for n in names)
    for k, colour in colours.items():
        pick = kind == k
        axes[1].scatter(geometric[pick], best[pick], s=18, c=colour, label=f"{k} ({int(pick.sum())})")
    top = max(geometric.max(), best.max()) * 1.05
    axes[1].plot([0, top], [0, top], "k:", lw=1)
    axes[1].set_xlabel(f"|residual|, {names[0]}, mm")
    axes[1].set_ylabel("|residual|, --model auto, mm")
    axes[1].set_title("per validation posture")
    axes[1].legend(fontsize=8, title="posture vs training", title_fontsize=8)
    for k, colour in colours.items():
        pick = kind == k
        axes[2].scatter(np.abs(shoulder[pick]), best[pick], s=18, c=colour)
    axes[2].set_xlabel("|gravity torque| on arm_2_joint (URDF inertials), N m")
    axes[2].set_ylabel("|residual|, --model auto, mm")
    axes[2].set_title("against the shoulder's load")
    fig.suptitle("TIAGo mocap, validation session (62 postures), models fitted on the training session", fontsize=11)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
