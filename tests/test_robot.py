"""Robot TOML loading and validation."""

import numpy as np
import pytest

from calsim.models.error_sets import TABLE2, make_error_table, param_names
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot, parse_robot, preset_names

GOOD_JOINT = "[[joint]]\na_mm = 100.0\nalpha_deg = 0.0\nd_mm = 0.0\ntheta_offset_deg = 0.0\nmin_deg = -90\nmax_deg = 90\n"


def test_presets_are_listed_and_load():
    assert {"kr10-paper", "kr10r1420"} <= set(preset_names())
    paper = load_robot("kr10-paper")
    assert paper.n_joints == 6 and paper.n_params == 24
    np.testing.assert_allclose(paper.dh[:, 0], [150, 610, 20, 0, 0, 0])
    np.testing.assert_allclose(paper.dh[:, 3], [450, 0, 0, 660, 0, 160])


def test_real_arm_preset_has_its_own_flange_and_axis_ranges():
    real = load_robot("kr10r1420")
    assert real.dh[5, 3] == 80.0
    np.testing.assert_allclose(
        np.degrees(real.limits), [[-170, 170], [-185, 65], [-137, 163], [-185, 185], [-120, 120], [-350, 350]]
    )
    assert list(real.signs) == [-1, 1, 1, -1, 1, -1]
    np.testing.assert_allclose(np.degrees(real.dh[:, 2]), [0, 0, -90, 0, 0, 0])


def test_robot_file_round_trips_through_to_toml():
    real = load_robot("kr10r1420").with_tool((1.0, 2.0, 3.0))
    again = parse_robot(real.to_toml())
    assert again == real


def test_robot_from_a_path(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text("name = 'two'\n" + GOOD_JOINT * 2)
    assert load_robot(str(path)).n_joints == 2


@pytest.mark.parametrize(
    "text, message",
    [
        ("name = 'x'\n" + GOOD_JOINT.replace("d_mm = 0.0\n", "") * 2, "missing field 'd_mm'"),
        ("name = 'x'\n" + GOOD_JOINT.replace("min_deg = -90", "min_deg = 120") * 2, "not below max_deg"),
        ("name = 'x'\n" + GOOD_JOINT.replace("a_mm = 100.0", "a_mm = 'long'") * 2, "'a_mm' must be a finite number"),
        ("name = 'x'\n" + GOOD_JOINT, "at least two"),
        ("name = 'x'\n[[joint]\n", "not valid TOML"),
        ("[[joint]]\n", "missing 'name'"),
        ("name = 'x'\n" + GOOD_JOINT + GOOD_JOINT.replace("max_deg = 90", "max_deg = 90\nsign = 2"), "'sign' must be"),
    ],
)
def test_malformed_robot_files_are_rejected_with_a_reason(text, message):
    with pytest.raises(InputError, match=message):
        parse_robot(text)


def test_unknown_robot_names_the_presets():
    with pytest.raises(InputError, match="kr10-paper"):
        load_robot("no-such-robot")


def test_error_sets():
    assert np.array_equal(make_error_table("table2", 6), TABLE2)
    assert not make_error_table("zero", 6).any()
    a = make_error_table("random", 6, rng=np.random.default_rng(3), length_mm=0.25, angle_rad=0.001)
    b = make_error_table("random", 6, rng=np.random.default_rng(3), length_mm=0.25, angle_rad=0.001)
    assert np.array_equal(a, b)
    assert np.abs(a[:, [0, 3]]).max() <= 0.25 and np.abs(a[:, [1, 2]]).max() <= 0.001
    assert np.abs(a[:, [1, 2]]).max() > 0.0005  # the bound is used, not just respected
    with pytest.raises(InputError):
        make_error_table("table2", 5)
    with pytest.raises(InputError):
        make_error_table("huge", 6)
    assert param_names(2) == ["da1", "dalpha1", "dtheta1", "dd1", "da2", "dalpha2", "dtheta2", "dd2"]
