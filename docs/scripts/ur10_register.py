"""Geometry from UR10 session B, re-registered with ``calsim register`` on 30 poses of session A, held out on the rest.

Usage (from the repository root, after the docs/real-data.md commands wrote the B calibrations
into FOLDER): ``python docs/scripts/ur10_register.py FOLDER [SEEDS]``. For each seed (default
0-4) the 30 registration poses are ``sort(default_rng(seed).permutation(11911)[:30])`` over the
data rows of A; ``calsim register`` is run on them with ``--validate`` on the other 11,881, and the
independent fit of tests/ur10_reference.py (numpy DH, scipy least squares) is scored on the same
split for the models it implements: registration only, full DH, DH + compliance of joints 2-4
(the URDF's masses), DH + harmonics, and DH + compliance + harmonics, the last also beside
``--model auto``. Prints a markdown table, mm RMS.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
import ur10_reference as reference  # noqa: E402

from calsim.models.columns import Columns  # noqa: E402
from calsim.models.dataset import read_dataset  # noqa: E402
from calsim.models.robot import load_robot  # noqa: E402

DATA = ROOT / "data" / "real" / "ipa-ur10"
SESSION_A = DATA / "Series_A" / "measurements_grid.csv"
SESSION_B = DATA / "Series_B" / "measurements_joint_configurations.csv"
OPTIONS = ["--point-columns", "measurement_x,measurement_y,measurement_z", "--units", "mm", "--angle-units", "rad"]
MODELS = {"registration": "ur10-registration.json", "dh": "ur10-dh.json", "dh+compliance 2-4": "ur10-dh-compliance.json", "dh+gravity": "ur10-dh-gravity.json",
          "dh+harmonics": "ur10-dh-harmonics.json", "dh+compliance+harmonics": "ur10-dh-compliance-harmonics.json", "auto": "ur10-auto.json"}
# The independent model each calsim calibration is compared with: auto against the richest one (issue 28, "Done when").
REFERENCE = {"auto": "dh+compliance+harmonics"}


def split(folder: Path, seed: int) -> tuple[Path, Path, np.ndarray]:
    lines = SESSION_A.read_bytes().split(b"\r\n")
    body = [line for line in lines[1:] if line]
    pick = np.sort(np.random.default_rng(seed).permutation(len(body))[:30])
    chosen = set(pick.tolist())
    fit, rest = folder / f"A30-{seed}.csv", folder / f"Arest-{seed}.csv"
    fit.write_bytes(b"\r\n".join([lines[0], *(body[i] for i in pick)]) + b"\r\n")
    rest.write_bytes(b"\r\n".join([lines[0], *(r for i, r in enumerate(body) if i not in chosen)]) + b"\r\n")
    return fit, rest, pick


def main(folder: Path, seeds) -> None:
    calsim = shutil.which("calsim") or str(Path(sys.executable).with_name("calsim"))
    robot = load_robot(DATA / "nominal" / "ur10_robot.urdf", tip_link="tool0")
    columns = Columns.parse(point_columns=OPTIONS[1], angle_units="rad")
    a, b = (read_dataset(p, robot=robot, columns=columns) for p in (SESSION_A, SESSION_B))
    urdf = DATA / "nominal" / "ur10_robot.urdf"
    torques_a, torques_b = reference.gravity_torques(a.q, urdf), reference.gravity_torques(b.q, urdf)
    geometry, _ = reference.full_dh(b.q, b.points_mm)
    independent = {"registration": {}, "dh": geometry}
    for name, options in {"dh+compliance 2-4": {"harmonic": ()}, "dh+harmonics": {"compliant": ()}, "dh+compliance+harmonics": {}}.items():
        if (folder / MODELS[name]).is_file() or REFERENCE.get("auto") == name and (folder / MODELS["auto"]).is_file():
            independent[name] = reference.full_model(b.q, b.points_mm, torques_b, **options)[0]
    print("| seed | model | calsim register, held out | independent (auto: dh+compliance+harmonics) | relative difference |")
    print("| --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            fit, rest, pick = split(Path(tmp), seed)
            others = np.setdiff1d(np.arange(a.n), pick)
            for name, file in MODELS.items():
                if not (folder / file).is_file():
                    continue
                out = Path(tmp) / "reg.json"
                run = subprocess.run([calsim, "register", str(fit), "--calibration", str(folder / file), *OPTIONS, "--validate", str(rest),
                                      "--out", str(out), "--quiet"], capture_output=True, text=True)
                if run.returncode:  # e.g. the calibrated robot file that result.json names is not beside it
                    sys.exit(f"calsim register with {file} exited {run.returncode}: {run.stderr.strip()}")
                got = json.loads(out.read_text())["validation"]["rms_mm"]
                ref, diff = "–", "–"
                model = independent.get(REFERENCE.get(name, name))
                if model is not None:
                    x, _ = reference.register(a.q[pick], a.points_mm[pick], dict(model, torques=torques_a[pick]))
                    expected = reference.rms(a.q[others], a.points_mm[others], dict(model, torques=torques_a[others]), x)
                    ref, diff = f"{expected:.4f}", f"{abs(got - expected) / expected:.1e}"
                print(f"| {seed} | {name} | {got:.4f} | {ref} | {diff} |", flush=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]), [int(s) for s in sys.argv[2].split(",")] if len(sys.argv) > 2 else range(5))
