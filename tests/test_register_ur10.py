"""``calsim register`` on the IPA UR10 sessions: geometry from B, re-registered on 30 poses of A (issue 28, "Done when").

The independent side is tests/ur10_reference.py (numpy DH from the data README's table, scipy
least squares). The 30-pose draw of a seed is ``sort(default_rng(seed).permutation(rows)[:30])``
over the data rows of session A (docs/real-data.md, "Re-registered on session A"); every other
row is held out. The default suite runs a slice; the whole sessions are in the slow set.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from calsim.models.columns import Columns
from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ur10_reference as reference  # noqa: E402

DATA = Path(__file__).resolve().parent.parent / "data" / "real" / "ipa-ur10"
SESSION_A = DATA / "Series_A" / "measurements_grid.csv"
SESSION_B = DATA / "Series_B" / "measurements_joint_configurations.csv"
URDF = DATA / "nominal" / "ur10_robot.urdf"
OPTIONS = ["--point-columns", "measurement_x,measurement_y,measurement_z", "--units", "mm", "--angle-units", "rad"]
ROBOT = ["--robot", URDF, "--tip-link", "tool0"]
REGISTRATION_ONLY = ["--fix", "*"]  # the nominal arm: every model parameter held, base and tool estimated


def draw(rows: int, seed: int, n: int = 30) -> np.ndarray:
    """The sorted indices of the ``n`` registration poses among ``rows`` data rows."""
    return np.sort(np.random.default_rng(seed).permutation(rows)[:n])


def split_rows(source: Path, folder: Path, pick: np.ndarray, *, limit: int | None = None) -> tuple[Path, Path]:
    """(picked rows, the rest) of a shipped file as two files, bytes as they are (CRLF); ``limit``: the first rows only."""
    lines = source.read_bytes().split(b"\r\n")
    body = [line for line in lines[1:] if line][:limit]
    chosen = set(int(i) for i in pick)
    fit, rest = folder / f"{source.stem}-fit.csv", folder / f"{source.stem}-rest.csv"
    fit.write_bytes(b"\r\n".join([lines[0], *(body[i] for i in sorted(chosen))]) + b"\r\n")
    rest.write_bytes(b"\r\n".join([lines[0], *(r for i, r in enumerate(body) if i not in chosen)]) + b"\r\n")
    return fit, rest


def head_rows(source: Path, folder: Path, rows: int) -> Path:
    lines = source.read_bytes().split(b"\r\n")
    path = folder / f"{source.stem}-head.csv"
    path.write_bytes(b"\r\n".join(lines[: rows + 1]) + b"\r\n")
    return path


@pytest.fixture(scope="module")
def robot():
    return load_robot(URDF, tip_link="tool0")


def _read(path: Path, robot):
    return read_dataset(path, robot=robot, columns=Columns.parse(point_columns=OPTIONS[1], angle_units="rad"))


def _run(cli, *args) -> None:
    res = cli(*args)
    assert res.code == 0, res.err


def _register(cli, fit: Path, rest: Path, calibration: Path, out: Path) -> dict:
    _run(cli, "register", fit, "--calibration", calibration, *OPTIONS, "--validate", rest, "--out", out, "--quiet")
    return json.loads(out.read_text())


def test_slice_registration_matches_an_independent_fit(tmp_path, cli, robot):
    """60 rows of B (registration only), re-registered on 30 of the first 230 rows of A, held out on the other 200."""
    b = head_rows(SESSION_B, tmp_path, 60)
    _run(cli, "calibrate", b, *ROBOT, *OPTIONS, "--estimate", "base,tool", *REGISTRATION_ONLY, "--method", "lm", "--out", tmp_path / "b.json", "--quiet")
    fit, rest = split_rows(SESSION_A, tmp_path, draw(230, 0), limit=230)
    doc = _register(cli, fit, rest, tmp_path / "b.json", tmp_path / "reg.json")
    a_fit, a_rest = _read(fit, robot), _read(rest, robot)
    x, fit_rms = reference.register(a_fit.q, a_fit.points_mm)
    assert (doc["n_poses"], doc["validation"]["n"]) == (30, 200)
    assert doc["rms_mm"] == pytest.approx(fit_rms, rel=1e-6)
    assert doc["validation"]["rms_mm"] == pytest.approx(reference.rms(a_rest.q, a_rest.points_mm, {}, x), rel=1e-6)


@pytest.fixture(scope="module")
def b_calibrations(tmp_path_factory):
    """calsim calibrate of all of session B: registration only and full DH (base and tool estimated), by the command."""
    from calsim.cli.main import main

    folder = tmp_path_factory.mktemp("ur10-b")
    out = {}
    for name, extra in (("registration", REGISTRATION_ONLY), ("dh", [])):
        out[name] = folder / f"{name}.json"
        try:
            main([str(a) for a in ("calibrate", SESSION_B, *ROBOT, *OPTIONS, "--estimate", "base,tool", *extra, "--method", "lm", "--out", out[name], "--quiet")])
        except SystemExit as exc:
            pytest.fail(f"calsim calibrate of session B ({name}) exited {exc.code}")
    return out


@pytest.fixture(scope="module")
def sessions(robot):
    return _read(SESSION_A, robot), _read(SESSION_B, robot)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_geometry_from_b_reregistered_on_30_poses_of_a_matches_an_independent_fit(tmp_path, cli, robot, b_calibrations, sessions, seed):
    """The registration-only figure within 3 % of the independent fit (the issue's bound; it agrees far closer), full DH within 1 %."""
    a, b = sessions
    pick = draw(a.n, seed)
    rest = np.setdiff1d(np.arange(a.n), pick)
    fit_file, rest_file = split_rows(SESSION_A, tmp_path, pick)
    geometry, _ = reference.full_dh(b.q, b.points_mm)
    for name, geo, rel in (("registration", {}, 0.03), ("dh", geometry, 0.01)):
        doc = _register(cli, fit_file, rest_file, b_calibrations[name], tmp_path / f"{name}.json")
        x, _ = reference.register(a.q[pick], a.points_mm[pick], geo)
        expected = reference.rms(a.q[rest], a.points_mm[rest], geo, x)
        assert doc["validation"]["n"] == a.n - 30
        assert doc["validation"]["rms_mm"] == pytest.approx(expected, rel=rel), name


def test_reference_gravity_torques_match_a_hand_computation():
    """At q = 0 the UR10 stretches horizontally: joint 2 carries every link beyond it on its lever, joint 3 the forearm and
    the wrist, joint 1 (vertical axis) nothing; a turn of joint 1 changes none of them (URDF masses and centres of mass)."""
    g = 9.81
    wrist = 1.96 + 1.96 + 0.202  # wrist 1-3 links, their centres on the wrist-1 axis' line or below it
    shoulder = g * (12.93 * 0.306 + 3.87 * (0.612 + 0.28615) + wrist * (0.612 + 0.5723))
    elbow = g * (3.87 * 0.28615 + wrist * 0.5723)
    q = np.zeros((2, 6))
    q[1, 0] = 1.1
    torques = reference.gravity_torques(q, URDF)
    assert np.abs(torques[:, 0]).max() < 1e-9
    assert np.abs(torques[:, 1]) == pytest.approx([shoulder] * 2, rel=1e-9)
    assert np.abs(torques[:, 2]) == pytest.approx([elbow] * 2, rel=1e-9)


@pytest.mark.slow
def test_compliance_and_harmonics_fit_of_b_reregistered_on_a_matches_an_independent_fit(tmp_path, cli, robot, sessions):
    """``--model dh+compliance+harmonics --compliance-joints 2,3,4`` of all of B: the fit's RMS and compliances as the
    independent model's (tests/ur10_reference.py: URDF masses, harmonics of joints 1-5, joint 6's being unobservable from
    a point on its axis), and the seed-0 held-out figure on A after ``calsim register`` within 1 %."""
    a, b = sessions
    calibration = tmp_path / "b.json"
    _run(cli, "calibrate", SESSION_B, *ROBOT, *OPTIONS, "--estimate", "base,tool", "--method", "lm", "--model", "dh+compliance+harmonics",
         "--compliance-joints", "2,3,4", "--out", calibration, "--quiet")
    fitted = json.loads(calibration.read_text())
    torques_a, torques_b = reference.gravity_torques(a.q, URDF), reference.gravity_torques(b.q, URDF)
    geometry, x_b, _ = reference.full_model(b.q, b.points_mm, torques_b)
    assert fitted["rms_mm"] == pytest.approx(reference.rms(b.q, b.points_mm, geometry, x_b), rel=1e-3)
    for j in (2, 3):  # the shoulder and the elbow carry the torque; wrist 1's compliance is poorly determined
        assert fitted["parameters"][f"c{j}_urad_per_nm"] == pytest.approx(geometry["compliance"][j - 1] * 1e6, rel=0.02)
    pick = draw(a.n, 0)
    rest = np.setdiff1d(np.arange(a.n), pick)
    fit_file, rest_file = split_rows(SESSION_A, tmp_path, pick)
    doc = _register(cli, fit_file, rest_file, calibration, tmp_path / "reg.json")
    x, _ = reference.register(a.q[pick], a.points_mm[pick], dict(geometry, torques=torques_a[pick]))
    expected = reference.rms(a.q[rest], a.points_mm[rest], dict(geometry, torques=torques_a[rest]), x)
    assert doc["validation"]["rms_mm"] == pytest.approx(expected, rel=0.01)
