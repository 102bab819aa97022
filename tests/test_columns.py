"""Named-column measurement files (models/columns.py): one set of measurements written in many
layouts reads back as the same Dataset; the mapping is recorded and the CLI uses it."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot

DATA = Path(__file__).resolve().parent.parent / "data"
BASE = read_dataset(DATA / "table2-n20-noise10um.csv")  # the format's own layout, q1_deg..q6_deg,x_mm,y_mm,z_mm
Q_NAMES = [f"q{i}_deg" for i in range(1, 7)]
P_NAMES = ["x_mm", "y_mm", "z_mm"]


def _table(names, columns, delimiter=",", head="", between=""):
    """CSV text: ``names`` header, then rows of the (N,) arrays ``columns`` (repr, exact), optional comments."""
    lines = [delimiter.join(names)]
    for r in range(len(columns[0])):
        lines.append(delimiter.join(c[r] if isinstance(c[r], str) else repr(float(c[r])) for c in columns))
        if r == 2 and between:
            lines.append(between)
    return head + "\n".join(lines) + "\n"


def _base_columns():
    return {**{n: BASE.q_deg[:, i] for i, n in enumerate(Q_NAMES)}, **{n: BASE.points_mm[:, i] for i, n in enumerate(P_NAMES)}}


def _write(tmp_path, text, name="m.csv", sidecar=False):
    """The CSV ``text`` (and, with ``sidecar``, a copy of BASE's sidecar beside it, which is still read)."""
    path = tmp_path / name
    path.write_text(text)
    if sidecar:
        path.with_suffix(".json").write_bytes((DATA / "table2-n20-noise10um.json").read_bytes())
    return path


def _same(a, b):
    assert np.array_equal(a.q_deg, b.q_deg) and np.array_equal(a.points_mm, b.points_mm) and a.meta == b.meta


def _layout(order, upper=False, delimiter=",", head="", between="", extra=None):
    cols = _base_columns()
    if extra:
        cols.update(extra)
    names = [n.upper() if upper else n for n in order]
    return _table(names, [cols[n] for n in order], delimiter, head, between)


STAMPS = np.array([f"2021-11-30T15:{i:02d}" for i in range(BASE.n)], dtype=object)
LAYOUTS = {
    "reordered": dict(order=P_NAMES[::-1] + Q_NAMES[3:] + Q_NAMES[:3]),
    "upper-case": dict(order=Q_NAMES + P_NAMES, upper=True),
    "semicolon": dict(order=Q_NAMES + P_NAMES, delimiter=";"),
    "tab": dict(order=Q_NAMES + P_NAMES, delimiter="\t"),
    "comments": dict(order=Q_NAMES + P_NAMES, head="# tracker export\n  # second note\n", between="# a comment between rows"),
    "extra columns": dict(order=["stamp", *Q_NAMES, "note", *P_NAMES], extra={"stamp": STAMPS, "note": np.array(["ok"] * BASE.n, dtype=object)}),
}


@pytest.mark.parametrize("layout", LAYOUTS, ids=list(LAYOUTS))
def test_every_layout_reads_as_the_same_dataset(tmp_path, layout):
    data = read_dataset(_write(tmp_path, _layout(**LAYOUTS[layout]), sidecar=True))
    _same(data, BASE)
    assert data.columns["joints"] == [n.upper() if LAYOUTS[layout].get("upper") else n for n in Q_NAMES]


def test_extra_columns_are_listed_as_ignored(tmp_path):
    data = read_dataset(_write(tmp_path, _layout(**LAYOUTS["extra columns"])))
    assert data.columns["ignored"] == ["stamp", "note"]
    assert BASE.columns["ignored"] == []


def test_metres_and_radians_under_own_names_read_as_the_same_dataset(tmp_path):
    """j1..j6 in rad and x, y, z in m: converted back to deg and mm to the last bits (rtol 1e-15)."""
    names = ["x", "y", "z", "j1", "j2", "j3", "j4", "j5", "j6"]
    text = _table(names, [*(BASE.points_mm / 1000.0).T, *np.radians(BASE.q_deg).T])
    spec = Columns.parse("j1,j2,j3,j4,j5,j6", "x,y,z", units="m", angle_units="rad")
    data = read_dataset(_write(tmp_path, text, sidecar=True), columns=spec)
    assert data.meta == BASE.meta
    np.testing.assert_allclose(data.q_deg, BASE.q_deg, rtol=1e-15, atol=1e-13)
    np.testing.assert_allclose(data.points_mm, BASE.points_mm, rtol=1e-15, atol=1e-12)
    assert data.columns == {"joints": names[3:], "points": [["x", "y", "z"]], "units": "m", "angle_units": "rad", "ignored": []}


def test_several_point_groups_are_several_targets_as_the_format_has_them(tmp_path):
    """x1_mm.. (the format's several-target layout) and --point-columns a,b,c;d,e,f give the same rows."""
    rng = np.random.default_rng(3)
    q, p = rng.uniform(-90, 90, (5, 6)), rng.uniform(-900, 900, (5, 6))
    offsets = [[0.0, 0.0, 100.0], [50.0, 0.0, 100.0]]
    sidecar = json.dumps({"tool_offsets_mm": offsets})
    own = _table(Q_NAMES + ["x1_mm", "y1_mm", "z1_mm", "x2_mm", "y2_mm", "z2_mm"], [*q.T, *p.T])
    named = _table(["B_X", "B_Y", "B_Z", *Q_NAMES, "A_X", "A_Y", "A_Z"], [*p[:, 3:].T, *q.T, *p[:, :3].T])
    _write(tmp_path, sidecar, "own.json"), _write(tmp_path, sidecar, "named.json")
    a = read_dataset(_write(tmp_path, own, "own.csv"))
    b = read_dataset(_write(tmp_path, named, "named.csv"), columns=Columns.parse(point_columns="a_x,a_y,a_z;b_x,b_y,b_z"))
    _same(a, b)
    assert a.n_targets == 2 and a.n == 10 and np.array_equal(a.points_mm[1], p[0, 3:])
    # the same offsets given as --targets instead of a sidecar
    c = read_dataset(_write(tmp_path, named, "bare.csv"), columns=Columns.parse(point_columns="a_x,a_y,a_z;b_x,b_y,b_z"), targets_mm=np.array(offsets))
    _same(a, c)


def _named_robot(prismatic=()):
    arm = load_robot("kr10-paper")
    joints = tuple(replace(j, name=f"axis_{i + 1}", kind="prismatic" if i in prismatic else "revolute") for i, j in enumerate(arm.joints))
    return replace(arm, joints=joints)


def test_a_named_chain_finds_its_joints_by_name(tmp_path):
    arm = _named_robot()
    cols = _base_columns()
    order = ["z_mm", *[f"AXIS_{i}" for i in (6, 5, 4, 3, 2, 1)], "x_mm", "y_mm"]
    values = {**cols, **{f"AXIS_{i}": cols[f"q{i}_deg"] for i in range(1, 7)}}
    data = read_dataset(_write(tmp_path, _table(order, [values[n] for n in order]), sidecar=True), robot=arm)
    _same(data, BASE)
    assert data.columns["joints"] == [f"AXIS_{i}" for i in range(1, 7)]
    # the format's own names still win when both are there
    assert read_dataset(_write(tmp_path, _layout(order=Q_NAMES + P_NAMES), "own.csv"), robot=arm).columns["joints"] == Q_NAMES


def test_a_prismatic_joint_is_a_length_in_the_file_units_and_mm_in_memory(tmp_path):
    """Joint 3 a slide: its column in metres (--units m) is mm in q_deg and in Dataset.q; the others deg / rad."""
    arm = _named_robot(prismatic=(2,))
    assert arm.prismatic.tolist() == [False, False, True, False, False, False]
    slide_mm = np.linspace(15.0, 350.0, BASE.n)
    q_file = np.radians(BASE.q_deg)
    q_file[:, 2] = slide_mm / 1000.0
    names = [f"axis_{i}" for i in range(1, 7)] + ["x", "y", "z"]
    text = _table(names, [*q_file.T, *(BASE.points_mm / 1000).T])
    data = read_dataset(_write(tmp_path, text), robot=arm, columns=Columns.parse(point_columns="x,y,z", units="m", angle_units="rad"))
    np.testing.assert_allclose(data.q_deg[:, 2], slide_mm, rtol=1e-15)
    np.testing.assert_allclose(np.delete(data.q_deg, 2, axis=1), np.delete(BASE.q_deg, 2, axis=1), rtol=1e-15, atol=1e-13)
    np.testing.assert_allclose(data.q[:, 2], slide_mm, rtol=1e-15)  # a length stays a length
    np.testing.assert_allclose(data.q[:, 0], np.radians(BASE.q_deg[:, 0]), rtol=1e-14)
    assert data.columns["prismatic"] == arm.prismatic.tolist()
    # calsim's own header names a slide q3_mm
    own = _table([*Q_NAMES[:2], "q3_mm", *Q_NAMES[3:], *P_NAMES], [*BASE.q_deg[:, :2].T, slide_mm, *BASE.q_deg[:, 3:].T, *BASE.points_mm.T])
    back = read_dataset(_write(tmp_path, own, "own.csv"), robot=arm)
    assert np.array_equal(back.q_deg[:, 2], slide_mm) and np.array_equal(back.q_deg[:, 3:], BASE.q_deg[:, 3:])


def test_a_sigma_column_is_carried_per_row_in_mm(tmp_path):
    sigma = np.linspace(0.1, 0.6, BASE.n)
    extra = {"marker_std_mm": sigma, "spread": sigma / 1000.0}
    text = _layout(order=[*Q_NAMES, "marker_std_mm", *P_NAMES, "spread"], extra=extra)
    path = _write(tmp_path, text)
    data = read_dataset(path, columns=Columns(sigma="marker_std_mm", units="m"))  # _mm: mm whatever --units
    assert np.array_equal(data.sigma_mm, sigma) and data.columns["sigma"] == "marker_std_mm" and data.columns["ignored"] == ["spread"]
    metres = read_dataset(path, columns=Columns(sigma="spread", units="m"))  # no suffix: --units
    np.testing.assert_allclose(metres.sigma_mm, sigma, rtol=1e-15)
    assert BASE.sigma_mm is None


def test_the_tiago_campaign_file_reads_with_its_own_names():
    """The shared TIAGo mocap file (x1..z4 in m, joints in rad, extra columns) reads with the issue's options."""
    path = Path("/work/shared/data/tiago-mocap/qualisys_2021-11-30_static_postures.csv")
    if not path.is_file():
        pytest.skip("the TIAGo data are not on this machine")
    joints = ",".join(["torso_lift_joint"] + [f"arm_{i}_joint" for i in range(1, 8)])
    data = read_dataset(path, n_joints=8, columns=Columns.parse(joints, "x1,y1,z1", units="m", angle_units="rad", sigma_column="marker_std_mm"))
    assert data.n == 37 and data.columns["ignored"] == ["x2", "y2", "z2", "x3", "y3", "z3", "x4", "y4", "z4", "shipped_row", "t_start_robot", "t_end_robot"]
    assert 0.0 < data.sigma_mm.max() <= 0.62 + 1e-9 and 100.0 < np.median(np.linalg.norm(data.points_mm, axis=1)) < 2000.0


# ---------------------------------------------------------------- the command line


def test_calibrate_on_an_own_layout_equals_the_format_and_records_the_mapping(cli, tmp_path):
    names = ["stamp", "J1", "J2", "J3", "J4", "J5", "J6", "X", "Y", "Z"]
    cols = [STAMPS, *np.radians(BASE.q_deg).T, *(BASE.points_mm / 1000).T]
    _write(tmp_path, "# a tracker export\n" + _table(names, cols, ";"), "own.csv")
    ref = cli("calibrate", DATA / "table2-n20-noise10um.csv", "--robot", "kr10-paper", "--method", "lm", "--out", tmp_path / "a.json", "--quiet")
    assert ref.code == 0, ref.err
    res = cli("calibrate", tmp_path / "own.csv", "--method", "lm", "--out", tmp_path / "b.json", "--quiet",
              "--joint-columns", "j1,j2,j3,j4,j5,j6", "--point-columns", "x,y,z", "--units", "m", "--angle-units", "rad")
    assert res.code == 0, res.err
    assert " ".join(res.err.split()).count("ignored column(s) stamp") == 1  # rich folds the line
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab")
    np.testing.assert_allclose(list(b["parameters"].values()), list(a["parameters"].values()), atol=1e-9)  # rad/m round trip: 1e-15 relative in the data
    assert b["columns"] == {"joints": names[1:7], "points": [["X", "Y", "Z"]], "units": "m", "angle_units": "rad", "ignored": ["stamp"]}
    assert a["columns"]["joints"] == Q_NAMES


def test_held_out_files_are_read_with_the_same_mapping(cli, tmp_path):
    for src, dst in (("table2-n20", "m"), ("table2-n20-val", "v")):
        data = read_dataset(DATA / f"{src}.csv")
        _write(tmp_path, _table(["a", "b", "c", "d", "e", "f", "px", "py", "pz", "extra"], [*data.q_deg.T, *data.points_mm.T, data.points_mm[:, 0]]), f"{dst}.csv")
        (tmp_path / f"{dst}.json").write_bytes((DATA / f"{src}.json").read_bytes())
    res = cli("calibrate", tmp_path / "m.csv", "--validate", tmp_path / "v.csv", "--method", "lm", "--out", tmp_path / "r.json", "--quiet",
              "--joint-columns", "a,b,c,d,e,f", "--point-columns", "px,py,pz")
    assert res.code == 0, res.err
    assert " ".join(res.err.split()).count("ignored column(s) extra") == 1  # both files, one line
    ref = cli("calibrate", DATA / "table2-n20.csv", "--validate", DATA / "table2-n20-val.csv", "--method", "lm", "--out", tmp_path / "ref.json", "--quiet")
    assert ref.code == 0
    doc, want = (json.loads((tmp_path / n).read_text()) for n in ("r.json", "ref.json"))
    assert doc["validation"]["mean_mm"] == want["validation"]["mean_mm"] and doc["parameters"] == want["parameters"]
