"""Dataset files: exact round trip, atomic writes, clear errors."""

import numpy as np
import pytest

from calsim.models.dataset import Dataset, read_dataset, write_dataset
from calsim.files.exceptions import InputError


def test_csv_and_sidecar_round_trip_exactly(tmp_path, rng):
    ds = Dataset(rng.uniform(-180, 180, (30, 6)), rng.normal(size=(30, 3)) * 1000 / 3, {"seed": 4, "noise": {"model": "isotropic", "sigma_mm": 0.01}})
    write_dataset(tmp_path / "m.csv", ds)
    back = read_dataset(tmp_path / "m.csv")
    assert np.array_equal(back.q_deg, ds.q_deg) and np.array_equal(back.points_mm, ds.points_mm)
    assert back.meta == ds.meta
    assert (tmp_path / "m.csv").read_text().splitlines()[0] == "q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm"


def _write(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    return path


HEADER = "q1_deg,q2_deg,x_mm,y_mm,z_mm\n"


@pytest.mark.parametrize(
    "text, message",
    [
        (HEADER + "1,2,3,nan,5\n", "not a finite number"),
        ("q1_deg,q2_deg,x_mm,y_mm\n1,2,3,4\n", "header"),
        (HEADER + "1,2,3,4\n", "fields"),
        (HEADER + "1,2,abc,4,5\n", "not a number"),
        (HEADER, "no data rows"),
        ("", "empty"),
    ],
)
def test_bad_csv_is_rejected_with_a_reason(tmp_path, text, message):
    with pytest.raises(InputError, match=message):
        read_dataset(_write(tmp_path, text))


def test_wrong_joint_count_is_rejected(tmp_path):
    with pytest.raises(InputError, match="2 joint columns, the robot has 6"):
        read_dataset(_write(tmp_path, HEADER + "1,2,3,4,5\n"), n_joints=6)
