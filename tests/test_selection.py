"""Choosing what is identified (optim/selection.py, the ``offsets`` model): fixed parameters stay at
nominal for every identifier, the fit equals an independent fit of the free parameters, and
``--model offsets --fix '*' --estimate base,tool`` is a rigid registration."""

import json

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.models.error_sets import make_error_table, param_names
from calsim.models.robot import load_robot
from calsim.optim import calibrate
from calsim.optim.selection import free_mask
from calsim.sim import IsotropicNoise, simulate

ROBOT = load_robot("kr10-paper").with_tool((30.0, 20.0, 100.0))  # off the J6 axis: dtheta6 and the tool are observable
NAMES = param_names(6)


def _data(n=25, seed=0, sigma=0.01, keep_alpha=True):
    """The arm with the seed's Table-2 errors (without its dalpha errors unless ``keep_alpha``), measured."""
    errors = make_error_table("table2", 6) * ([1.0, 1.0 if keep_alpha else 0.0, 1.0, 1.0])
    return simulate(ROBOT, errors, n, noise=IsotropicNoise(sigma), seed=seed)


@pytest.mark.parametrize(
    "fix, free, fixed",
    [
        ("dalpha*", None, [n for n in NAMES if n.startswith("dalpha")]),
        (None, "dtheta*", [n for n in NAMES if not n.startswith("dtheta")]),
        ("d*", "dtheta2,dd*", [n for n in NAMES if n.startswith("d") and not (n == "dtheta2" or n.startswith("dd"))]),
        ("DA1", None, ["da1"]),  # patterns are case-insensitive
        (None, None, []),
    ],
)
def test_patterns_select_the_fixed_names(fix, free, fixed):
    mask = free_mask(NAMES, 3, fix, free)
    assert [n for n, m in zip(NAMES, mask) if not m] == fixed
    assert mask[-3:].all()  # frame blocks always free


def _positions(x_dh, q):
    """Independent prediction: the 4x4 DH frames (models.kinematics.frames, not the fused kernel), target offset applied here."""
    f = kinematics.frames(ROBOT, x_dh, q)[:, -1]
    return f[:, :3, :3] @ ROBOT.tool + f[:, :3, 3]


def test_lm_with_fixed_parameters_is_least_squares_on_the_free_columns():
    """--fix 'dalpha*' with LM: the fixed entries stay exactly 0, the others equal a Gauss-Newton fit
    (central-difference Jacobian of the frames path) over the same free, identifiable columns. The
    arm has no dalpha errors, so the reduced model is right and its fit well conditioned."""
    data = _data(keep_alpha=False)
    cal = calibrate(ROBOT, data, method="lm", fix="dalpha*")
    fixed = [NAMES.index(n) for n in cal.record.selection["fixed"]]
    assert cal.record.selection == {"fix": ["dalpha*"], "free": [], "fixed": [f"dalpha{i}" for i in range(1, 7)]}
    assert np.all(cal.x[fixed] == 0.0)
    assert set(cal.identifiability.names).isdisjoint(cal.record.selection["fixed"])  # the report covers the free set
    cols = [NAMES.index(n) for n in cal.record.identified]
    assert not set(cols) & set(fixed)
    x = np.zeros(24)
    for _ in range(12):  # Gauss-Newton, independent of calsim's solver and analytic Jacobian
        r = (_positions(x, data.q) - data.points_mm).reshape(-1)
        jac = np.empty((r.size, len(cols)))
        for k, c in enumerate(cols):
            step = np.zeros(24)
            step[c] = 1e-6
            jac[:, k] = ((_positions(x + step, data.q) - _positions(x - step, data.q)) / 2e-6).reshape(-1)
        x[cols] -= np.linalg.lstsq(jac, r, rcond=None)[0]
    np.testing.assert_allclose(cal.x, x, atol=1e-8)  # mm / rad: far below the 0.01 mm noise's effect
    # without --fix the same data move the dalpha entries too (to fit the noise): fixing changed the problem
    assert np.all(calibrate(ROBOT, data, method="lm").x[fixed] != 0.0)


def test_a_swarm_searches_only_the_free_parameters():
    data = _data(seed=2)
    cal = calibrate(ROBOT, data, method="pso", seed=0, budget=2000, model="offsets", fix="dtheta1,dtheta6")
    assert cal.problem.n_free == 4 and cal.x[0] == 0.0 and cal.x[5] == 0.0
    assert np.any(cal.x[1:5] != 0.0)


def _kabsch(a, b):
    """R, t minimising |R a + t - b| (SVD), the textbook rigid registration."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, cb - rot @ ca


FRAME = Rotation.from_rotvec([0.3, -0.5, 1.1]).as_matrix(), np.array([1500.0, -800.0, 300.0])  # tracker frame, metres away and turned


def _in_tracker_frame(tool_error=(0.0, 0.0, 0.0), sigma=0.02, n=30, seed=4):
    """The nominal arm (no DH errors) measured in FRAME, its target off by ``tool_error`` mm."""
    rng = np.random.default_rng(seed)
    q = np.radians(simulate(ROBOT, np.zeros((6, 4)), n, noise=IsotropicNoise(0.0), seed=seed).q_deg)
    actual = ROBOT.with_tool(ROBOT.tool + np.asarray(tool_error))
    base = kinematics.positions(actual, np.zeros(24), q)
    rot, trans = FRAME
    return Dataset(np.degrees(q), base @ rot.T + trans + rng.normal(0.0, sigma, base.shape))


def test_offsets_all_fixed_with_base_is_the_textbook_rigid_registration():
    data = _in_tracker_frame()
    cal = calibrate(ROBOT, data, method="lm", model="offsets", fix="*", estimate=("base",))
    assert cal.problem.n_free == 6 and np.all(cal.x[:6] == 0.0)
    rot, trans = _kabsch(kinematics.positions(ROBOT, np.zeros(24), data.q), data.points_mm)
    base = cal.record.frames["base"]
    np.testing.assert_allclose(base["rotation"], rot, atol=1e-9)
    np.testing.assert_allclose(base["translation_mm"], trans, atol=1e-6)
    np.testing.assert_allclose(base["rotation"], FRAME[0], atol=1e-4)  # and near the truth (0.02 mm noise over ~1 m)


def test_offsets_all_fixed_with_base_and_tool_is_registration_and_target_fit():
    """--model offsets --fix '*' --estimate base,tool: the 9-parameter fit of a frame and the target,
    against scipy's least squares over (rotation vector, shift, target) written here."""
    data = _in_tracker_frame(tool_error=(1.0, -0.5, 2.0))
    cal = calibrate(ROBOT, data, method="lm", model="offsets", fix="*", estimate=("base", "tool"))
    assert cal.record.selection["fixed"] == [f"dtheta{i}" for i in range(1, 7)]
    frames = kinematics.frames(ROBOT, np.zeros(24), data.q)[:, -1]

    def residual(v):
        rot = Rotation.from_rotvec(v[:3]).as_matrix()
        points = frames[:, :3, :3] @ (ROBOT.tool + v[6:]) + frames[:, :3, 3]
        return (points @ rot.T + v[3:6] - data.points_mm).reshape(-1)

    start_rot, start_t = _kabsch(kinematics.positions(ROBOT, np.zeros(24), data.q), data.points_mm)
    ref = least_squares(residual, np.concatenate([Rotation.from_matrix(start_rot).as_rotvec(), start_t, np.zeros(3)]), xtol=1e-15, ftol=1e-15, gtol=1e-15)
    predicted = cal.problem.predict(cal.x)
    np.testing.assert_allclose(predicted, residual(ref.x).reshape(-1, 3) + data.points_mm, atol=1e-6)
    dtool = [cal.parameters[f"tool_{a}_mm"] for a in "xyz"]
    np.testing.assert_allclose(dtool, ref.x[6:], atol=1e-6)
    np.testing.assert_allclose(dtool, [1.0, -0.5, 2.0], atol=0.05)  # the true target error, to the noise


def test_the_command_line_records_what_was_fixed(cli, tmp_path):
    from calsim.models.dataset import write_dataset

    write_dataset(tmp_path / "m.csv", _data(seed=5))
    res = cli("calibrate", tmp_path / "m.csv", "--robot", "kr10-paper", "--tool-offset", "30,20,100", "--method", "lm",
              "--fix", "dalpha*,da6", "--out", tmp_path / "r.json", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["selection"]["fixed"] == [n for n in NAMES if n.startswith("dalpha") or n == "da6"]  # in parameter order
    assert all(doc["parameters"][n] == 0.0 for n in doc["selection"]["fixed"])
    assert doc["identifiability"]["n_params"] == 17
    res = cli("identifiability", "--fix", "dalpha*,da6", "--json")
    assert res.code == 0 and json.loads(res.out)["selection"]["fixed"] == doc["selection"]["fixed"] and json.loads(res.out)["n_params"] == 17


def test_offsets_is_the_dh_model_with_only_dtheta_free():
    """On an all-revolute arm --model offsets and --model dh --free 'dtheta*' are the same fit."""
    data = _data(seed=6)
    a = calibrate(ROBOT, data, method="lm", model="offsets")
    b = calibrate(ROBOT, data, method="lm", free="dtheta*")
    assert a.problem.names == [f"dtheta{i}" for i in range(1, 7)]
    np.testing.assert_allclose(a.x, b.x[2::4], atol=1e-10)
    np.testing.assert_allclose(a.problem.predict(a.x), b.problem.predict(b.x), atol=1e-9)
    assert a.record.error_table == b.record.error_table
