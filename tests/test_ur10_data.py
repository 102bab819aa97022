"""The IPA UR10 laser-tracker sessions read as they are, and calibrated (issue 28 items 1-2, issue 26 item 6, issue 30).

The files (data/real/ipa-ur10, MIT) are ';'-separated with decimal commas and CRLF line ends, an
Excel-mangled time stamp, joints in radians under the URDF's joint names. The default suite reads
slices of them; the slow set calibrates a whole session and compares with an independent numpy /
scipy model of the same arm (tests/ur10_reference.py).
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from calsim.files.exceptions import InputError
from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))
from audit_support import assert_clean_refusal  # noqa: E402

DATA = Path(__file__).resolve().parent.parent / "data" / "real" / "ipa-ur10"
SESSION_A = DATA / "Series_A" / "measurements_grid.csv"
SESSION_B = DATA / "Series_B" / "measurements_joint_configurations.csv"
URDF = DATA / "nominal" / "ur10_robot.urdf"
JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
POINTS = ("measurement_x", "measurement_y", "measurement_z")
OPTIONS = ["--point-columns", ",".join(POINTS), "--units", "mm", "--angle-units", "rad"]


@pytest.fixture(scope="module")
def robot():
    return load_robot(URDF, tip_link="tool0")


def _slice(source: Path, folder: Path, rows: int, name: str = "slice.csv", edit=None) -> Path:
    """The header and the first ``rows`` data lines of a shipped file, bytes as they are (CRLF); ``edit(lines)`` may change them."""
    lines = source.read_bytes().split(b"\r\n")[: rows + 1]
    if edit is not None:
        edit(lines)
    path = folder / name
    path.write_bytes(b"\r\n".join(lines) + b"\r\n")
    return path


def _by_hand(path: Path, names) -> np.ndarray:
    """The named columns of a ';' / decimal-comma file, parsed with str.split and float: (N, len(names))."""
    rows = [line.split(";") for line in path.read_text().splitlines()]
    index = [rows[0].index(n) for n in names]
    return np.array([[float(r[i].replace(",", ".")) for i in index] for r in rows[1:]])


def _columns(angle_units="rad") -> Columns:
    return Columns.parse(point_columns=",".join(POINTS), angle_units=angle_units)


@pytest.mark.parametrize("source", [SESSION_A, SESSION_B], ids=["A", "B"])
def test_decimal_comma_file_reads_without_options(tmp_path, robot, source):
    path = _slice(source, tmp_path, 40)
    data = read_dataset(path, robot=robot, columns=_columns())
    expected = _by_hand(path, JOINTS + POINTS)
    assert data.n == 40
    assert np.allclose(data.q_deg, np.degrees(expected[:, :6]), rtol=0, atol=1e-12)
    assert np.array_equal(data.points_mm, expected[:, 6:])
    assert data.columns["joints"] == list(JOINTS)  # found by the URDF's joint names, no --joint-columns
    assert "Timestamp" in data.columns["ignored"] and "measurement_temperature" in data.columns["ignored"]


def test_excel_timestamp_is_ignored_not_parsed(tmp_path, robot):
    path = _slice(SESSION_B, tmp_path, 25)
    assert path.read_text().splitlines()[1].startswith("2,02011E+13;")  # the mangled stamp is there
    data = read_dataset(path, robot=robot, columns=_columns())
    assert data.n == 25 and data.columns["ignored"][0] == "Timestamp"


def test_comma_separated_copy_keeps_point_decimals(tmp_path, robot):
    semicolon = _slice(SESSION_B, tmp_path, 30)
    comma = tmp_path / "comma.csv"
    comma.write_text(semicolon.read_text().replace(",", ".").replace(";", ","))
    a = read_dataset(semicolon, robot=robot, columns=_columns())
    b = read_dataset(comma, robot=robot, columns=_columns())
    assert np.array_equal(a.q_deg, b.q_deg) and np.array_equal(a.points_mm, b.points_mm)
    quoted = tmp_path / "quoted.csv"
    lines = comma.read_text().splitlines()
    lines[3] = lines[3].replace(lines[3].split(",")[7], '"-0,5"', 1)
    quoted.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 4, column shoulder_pan_joint: -0,5 has a decimal comma in a ','-separated file"):
        read_dataset(quoted, robot=robot, columns=_columns())


def test_mixed_decimal_marks_refused_naming_the_line(tmp_path, robot, cli):
    def point_on_line_6(lines):
        fields = lines[5].split(b";")
        fields[14] = fields[14].replace(b",", b".")  # measurement_x written with a decimal point
        lines[5] = b";".join(fields)

    path = _slice(SESSION_B, tmp_path, 30, edit=point_on_line_6)
    shown = path.read_text().splitlines()[5].split(";")[14]
    with pytest.raises(InputError, match=rf"line 6 writes {re.escape(shown)} with a decimal point where line 2 wrote -3,14159 with a decimal comma"):
        read_dataset(path, robot=robot, columns=_columns())
    res = cli("calibrate", path, "--robot", URDF, "--tip-link", "tool0", *OPTIONS, "--estimate", "base,tool", "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert_clean_refusal(res, "line 6 writes")
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("cell, expected", [("1_5", "digits are not grouped with '_'"), ("1_000,5", "digits are not grouped with '_'"), ("\u0661\u0662", "'\u0661\u0662'")])
@pytest.mark.parametrize("delimiter", [";", ","])
def test_what_float_alone_would_take_is_refused(tmp_path, delimiter, cell, expected):
    path = tmp_path / "u.csv"
    rows = [delimiter.join(f"q{i}_deg" for i in range(1, 7)) + delimiter + delimiter.join(("x_mm", "y_mm", "z_mm"))]
    rows += [delimiter.join(["10"] * 9)] * 3 + [delimiter.join(["10", cell if delimiter == ";" else cell.replace(",", "")] + ["10"] * 7)]
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(InputError, match=rf"line 5, column q2_deg: not a number .*{re.escape(expected)}"):
        read_dataset(path)


def test_radians_read_as_degrees_are_refused_naming_radians(tmp_path, robot, cli):
    path = _slice(SESSION_B, tmp_path, 60)
    largest = float(np.max(np.abs(_by_hand(path, JOINTS))))
    assert largest < 2 * math.pi
    with pytest.raises(InputError, match=rf"joint columns look like radians \(max \|q\| {largest:.2f} over 60 rows\); add --angle-units rad"):
        read_dataset(path, robot=robot, columns=_columns("deg"))
    no_flag = [o for o in OPTIONS if o not in ("--angle-units", "rad")]
    res = cli("calibrate", path, "--robot", URDF, "--tip-link", "tool0", *no_flag, "--estimate", "base,tool", "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert_clean_refusal(res, "add --angle-units rad")
    assert not (tmp_path / "r.json").exists()


def test_degrees_given_as_radians_are_refused_naming_degrees(tmp_path, robot):
    path = _slice(SESSION_B, tmp_path, 30)
    values = _by_hand(path, JOINTS)
    text = path.read_text().splitlines()
    for k in range(1, len(text)):  # the same rows with the joints in degrees
        fields = text[k].split(";")
        fields[7:13] = [repr(float(np.degrees(v))).replace(".", ",") for v in values[k - 1]]
        text[k] = ";".join(fields)
    path.write_text("\n".join(text) + "\n")
    assert read_dataset(path, robot=robot, columns=_columns("deg")).n == 30
    largest = float(np.degrees(np.max(np.abs(values))))
    with pytest.raises(InputError, match=rf"joint columns look like degrees \(max \|q\| {largest:.4g} over 30 rows"):
        read_dataset(path, robot=robot, columns=_columns("rad"))


def test_few_rows_or_no_sweep_are_not_called_radians(tmp_path, robot):
    """The guess needs MIN_UNIT_ROWS rows and a joint sweeping a radian: a pose set near home in degrees reads."""
    few = _slice(SESSION_B, tmp_path, 10, "few.csv")
    assert read_dataset(few, robot=robot, columns=_columns("deg")).n == 10
    home = tmp_path / "home.csv"
    home.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm\n" + "".join(f"{0.01 * k},0,0,0,0,0,1,2,3\n" for k in range(40)))
    assert read_dataset(home).n == 40


def test_long_column_name_is_shortened_in_messages(tmp_path, cli):
    name = "m" * 60_000
    path = tmp_path / "wide.csv"
    path.write_text(f"q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,{name},y_mm,z_mm\n" + "1,2,3,4,5,6,7,8,9\n" * 3)
    res = cli("calibrate", path, "--point-columns", "x_mm,y_mm,z_mm", "--method", "lm", "--out", tmp_path / "r.json", "--quiet")
    assert_clean_refusal(res, "the header is missing x_mm")
    assert len(res.err) < 2000 and "m" * 77 + "..." in res.err and "m" * 81 not in res.err
    bad = tmp_path / "cell.csv"
    bad.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg,x_mm,y_mm,z_mm\n1,2,3,4,5,6,7,8," + "9" * 30_000 + "z\n")
    with pytest.raises(InputError) as caught:
        read_dataset(bad)
    assert "not a number" in str(caught.value) and len(str(caught.value)) < 300


@pytest.mark.parametrize("reader", ["poses", "targets"])
def test_long_header_is_shortened_in_pose_and_target_file_messages(tmp_path, reader):
    from calsim.cli.compensate_cmd import read_targets
    from calsim.models.pose_files import read_poses

    path = tmp_path / "p.csv"
    path.write_text("q1_deg,q2_deg,q3_deg,q4_deg,q5_deg,q6_deg," + "w" * 60_000 + "\n" + "1,2,3,4,5,6,7\n")
    with pytest.raises(InputError, match="got q1_deg") as caught:
        read_poses(path, 6) if reader == "poses" else read_targets(path, 6)
    assert len(str(caught.value)) < 600 and str(caught.value).endswith("...")


def test_file_not_utf8_named_by_line_and_byte(tmp_path, robot):
    path = _slice(SESSION_B, tmp_path, 30, edit=lambda lines: lines.__setitem__(3, lines[3] + b"\xb0C"))
    with pytest.raises(InputError, match=r"cannot read line 4: byte 0xb0 is not UTF-8 text; save the file as UTF-8") as caught:
        read_dataset(path, robot=robot, columns=_columns())
    assert "codec" not in str(caught.value)


def test_session_a_reads_whole(robot):
    """All 11,911 rows of session A (its reading speed is measured by docs/scripts/ur10_read_speed.py, not asserted)."""
    data = read_dataset(SESSION_A, robot=robot, columns=_columns())
    assert data.n == 11_911 and data.columns["joints"] == list(JOINTS)


# ---------------------------------------------------------------- whole sessions (slow)


def _calibrate(cli, data: Path, out: Path, *extra) -> dict:
    import json

    res = cli("calibrate", data, "--robot", URDF, "--tip-link", "tool0", *OPTIONS, "--estimate", "base,tool", "--method", "lm", "--out", out, "--quiet", *extra)
    assert res.code == 0, res.err
    return json.loads(out.read_text())


@pytest.mark.slow
def test_registration_of_session_b_matches_an_independent_fit(tmp_path, cli, robot):
    """Nominal arm, base and tool estimated on all 1,495 poses: calsim's RMS is scipy's (one well-posed 9-parameter problem)."""
    import ur10_reference as reference

    data = read_dataset(SESSION_B, robot=robot, columns=_columns())
    _, expected = reference.register(data.q, data.points_mm)
    result = _calibrate(cli, SESSION_B, tmp_path / "reg.json", "--fix", "*")
    assert result["rms_mm"] == pytest.approx(expected, rel=1e-4)


@pytest.mark.slow
def test_full_dh_held_out_on_session_b_matches_an_independent_fit(tmp_path, cli, robot):
    """Every fourth pose of B fitted (DH errors, base, tool), the rest held out: calsim's held-out RMS within 1 % of scipy's."""
    import ur10_reference as reference

    lines = SESSION_B.read_bytes().split(b"\r\n")
    body = [line for line in lines[1:] if line]
    fit, test = tmp_path / "fit.csv", tmp_path / "test.csv"
    fit.write_bytes(b"\r\n".join([lines[0], *body[0::4]]) + b"\r\n")
    test.write_bytes(b"\r\n".join([lines[0], *[r for k, r in enumerate(body) if k % 4]]) + b"\r\n")
    a, b = (read_dataset(p, robot=robot, columns=_columns()) for p in (fit, test))
    geometry, registration = reference.full_dh(a.q, a.points_mm)
    expected = reference.rms(b.q, b.points_mm, geometry, registration)
    result = _calibrate(cli, fit, tmp_path / "dh.json", "--validate", test)
    assert result["validation"]["rms_mm"] == pytest.approx(expected, rel=0.01)
