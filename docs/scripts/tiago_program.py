"""The TIAGo program compensation figures (docs/real-data.md "compensating a program", docs/workflow.md).

    python docs/scripts/tiago_program.py program tiago-mocap program.csv
    python docs/scripts/tiago_program.py moves program.csv commands.csv [more commands.csv ...]
    python docs/scripts/tiago_program.py miss program.csv result.json

``program``: the validation session's postures that lie inside the URDF's joint ranges, written as a
program (q1_mm torso, q2_deg..q8_deg); they are commanded, never fitted. ``moves``: per commands
file, how many rows are ``ok``, the torso's smallest / largest change (mm) and each arm joint's
largest |change| (deg) against the program. ``miss``: how far the calibrated arm's point is from
the nominal model's (at the calibration's registration) at the program's postures, as it is and
after the best rigid transform between the two point sets (what a registration could still take).
"""

import csv
import sys
from pathlib import Path

import numpy as np

from calsim.models.robot import load_robot

JOINTS = ["torso_lift_joint"] + [f"arm_{k}_joint" for k in range(1, 8)]
HEADER = "q1_mm," + ",".join(f"q{k}_deg" for k in range(2, 9))


def program(folder: Path, out: Path) -> None:
    with open(folder / "qualisys_2021-11-26_static_postures.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    q = np.array([[float(r[n]) for n in JOINTS] for r in rows])
    q[:, 0] *= 1000.0  # m -> mm
    q[:, 1:] = np.degrees(q[:, 1:])
    robot = load_robot(str(folder / "tiago_48_schunk.urdf"), tip_link="wrist_ft_tool_link")
    lower, upper = robot.q_to_file(robot.limits.T)
    inside = np.all((q >= lower) & (q <= upper), axis=1)
    out.write_text(HEADER + "\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in q[inside]))
    print(f"wrote {out}: {inside.sum()} of {len(q)} postures inside the joint ranges")


def moves(prog: Path, commands: list[Path]) -> None:
    q = np.loadtxt(prog, delimiter=",", skiprows=1)
    for path in commands:
        cmd = np.genfromtxt(path, delimiter=",", skip_header=1, usecols=range(8))
        status = np.genfromtxt(path, delimiter=",", skip_header=1, usecols=[8], dtype=str)
        d = cmd - q
        joints = " ".join(f"{v:.2f}" for v in np.abs(d[:, 1:]).max(axis=0))
        print(f"{path}: ok {np.sum(status == 'ok')}/{len(status)}; torso {d[:, 0].min():+.2f} / {d[:, 0].max():+.2f} mm; "
              f"arm joints max |dq| deg: {joints} (max {np.abs(d[:, 1:]).max():.2f})")


def miss(prog: Path, result: Path) -> None:
    from calsim.models.calibration_files import read_calibration
    from calsim.optim.compensation import nominal_arm

    arm = read_calibration(result)
    q = arm.nominal.q_from_file(np.loadtxt(prog, delimiter=",", skiprows=1))
    a, b = nominal_arm(arm).positions(q), arm.positions(q)
    u, _, vt = np.linalg.svd((a - a.mean(0)).T @ (b - b.mean(0)))  # Kabsch: rotation taking a onto b
    rot = vt.T @ np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))]) @ u.T
    left = np.linalg.norm((a - a.mean(0)) @ rot.T + b.mean(0) - b, axis=1)
    raw = np.linalg.norm(a - b, axis=1)
    angle = np.degrees(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1)))
    print(f"{result}: miss median {np.median(raw):.2f} max {raw.max():.2f} mm; after the best rigid transform "
          f"({angle:.2f} deg, {np.linalg.norm(b.mean(0) - rot @ a.mean(0)):.2f} mm) median {np.median(left):.2f} max {left.max():.2f} mm")


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "program":
        program(Path(sys.argv[2]), Path(sys.argv[3]))
    elif len(sys.argv) >= 4 and sys.argv[1] == "moves":
        moves(Path(sys.argv[2]), [Path(p) for p in sys.argv[3:]])
    elif len(sys.argv) == 4 and sys.argv[1] == "miss":
        miss(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        sys.exit(__doc__)
