"""CPU time of reading UR10 session A (11,911 rows) with calsim's reader against a bare csv + float floor.

Run from the repository: ``python docs/scripts/ur10_read_speed.py``. Prints the median of 7 reads
of each: ``read_dataset`` on the shipped ';' / decimal-comma file, the same on a ',' / '.' copy,
and the floor (csv.reader and float over the same nine columns, no checks), and checks that the
three give the same numbers.
"""

from __future__ import annotations

import csv
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset

SESSION_A = Path(__file__).resolve().parents[2] / "data" / "real" / "ipa-ur10" / "Series_A" / "measurements_grid.csv"
JOINTS = "shoulder_pan_joint,shoulder_lift_joint,elbow_joint,wrist_1_joint,wrist_2_joint,wrist_3_joint"
POINTS = "measurement_x,measurement_y,measurement_z"


def floor(path: Path, delimiter: str) -> np.ndarray:
    with path.open(newline="") as fh:
        rows = csv.reader(fh, delimiter=delimiter)
        names = next(rows)
        picks = [names.index(n) for n in (JOINTS + "," + POINTS).split(",")]
        return np.array([[float(r[i].replace(",", ".")) for i in picks] for r in rows])


def cpu_median(call, repeats: int = 7) -> tuple[float, object]:
    times = []
    for _ in range(repeats):
        start = time.process_time()
        out = call()
        times.append(time.process_time() - start)
    return statistics.median(times), out


def main() -> None:
    columns = Columns.parse(joint_columns=JOINTS, point_columns=POINTS, angle_units="rad")
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / "a_points.csv"
        copy.write_text(SESSION_A.read_text().replace(",", ".").replace(";", ","))
        shipped, a = cpu_median(lambda: read_dataset(SESSION_A, n_joints=6, columns=columns))
        points, b = cpu_median(lambda: read_dataset(copy, n_joints=6, columns=columns))
        bare, c = cpu_median(lambda: floor(SESSION_A, ";"))
    same = np.array_equal(a.points_mm, b.points_mm) and np.array_equal(a.points_mm, c[:, 6:]) and np.array_equal(a.q_deg, b.q_deg)
    print(f"session A, {a.n} rows, CPU s (median of 7): read_dataset shipped {shipped:.3f}, read_dataset ',' copy {points:.3f}, "
          f"bare csv + float {bare:.3f}; same numbers: {same}")


if __name__ == "__main__":
    main()
