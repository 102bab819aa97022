"""Model selection and ridge regularisation by cross-validation (optim/model_selection.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calsim.models.error_sets import make_world
from calsim.files.exceptions import InputError
from calsim.models.robot import load_robot
from calsim.models.world import World
from calsim.optim.local import LevenbergMarquardt, identifiable_basis
from calsim.optim.misfit import noise_statement
from calsim.optim.model_selection import (
    RidgeLeastSquares, basis_scale, cross_validate, effective_dof, fold_of_poses, linearise, select,
)
from calsim.optim.problem import Problem
from calsim.optim.robust import subset
from calsim.sim.campaign import simulate
from calsim.sim.noise import IsotropicNoise

ROBOT = load_robot("kr10-paper")
TABLE2 = make_world("table2", ROBOT)


def _tilted() -> World:
    """Table-2 DH errors plus a 1 mrad tilt of axis 3 towards axis 2 (about y of DH frame 2): Hayati's beta, no DH table."""
    p = np.zeros((6, 6))
    p[1, 4] = 1e-3
    return World(ROBOT, TABLE2.dh_errors, np.zeros(6), p)


def _data(world, n=50, seed=1, sigma=0.01):
    return simulate(world, n_poses=n, noise=IsotropicNoise(sigma), seed=seed)


def test_auto_picks_a_model_that_contains_a_tilted_parallel_axis():
    data = _data(_tilted())
    sel = select(ROBOT, data, noise=noise_statement(data)[0])
    rows = {r.model: r for r in sel.rows}
    assert sel.winner.split("+")[0] in ("dh-hayati", "joint-frames")
    assert rows[sel.winner].cv_rms_mm < rows["dh"].cv_rms_mm / 5  # dh cannot hold the tilt: ~20x the noise
    assert rows["dh"].p_value < 0.01 and rows[sel.winner].p_value > 0.01  # the misfit column agrees


# leave-one-out refits twelve models 50 times (over ~5 s): in the slow set (`python -m pytest -m slow`,
# CI runs it); the default suite keeps 5-fold here and `--cv loo` in the command-line test below
@pytest.mark.parametrize("folds", [5, pytest.param(None, marks=pytest.mark.slow)], ids=["5-fold", "loo"])
def test_auto_on_a_dh_world_picks_the_simplest_model_within_one_standard_error(folds):
    data = _data(TABLE2)
    sel = select(ROBOT, data, folds=folds)
    scored = [r for r in sel.rows if r.cv_rms_mm is not None]
    winner = next(r for r in sel.rows if r.model == sel.winner)
    lowest = min(scored, key=lambda r: r.cv_rms_mm)
    assert sel.lowest == lowest.model and winner.cv_rms_mm <= lowest.cv_rms_mm + lowest.cv_se_mm  # the one-standard-error rule
    assert all(r.identifiable >= winner.identifiable for r in scored if r.cv_rms_mm <= lowest.cv_rms_mm + lowest.cv_se_mm)
    assert winner.cv_rms_mm <= next(r.cv_rms_mm for r in sel.rows if r.model == "dh") + lowest.cv_se_mm
    assert winner.fit_rms_mm < winner.cv_rms_mm < 0.01 * np.sqrt(3) * 1.3  # held out: above the fit, near the noise's 3-D RMS


def test_linearised_fold_fits_match_refitting_each_fold():
    """The CV figure against an independent computation: a full nonlinear LM fit per fold."""
    data = _data(TABLE2, n=30, seed=5)
    problem = Problem.from_dataset(ROBOT, data)
    basis = identifiable_basis(problem)
    fit = LevenbergMarquardt().solve(problem)
    fold = fold_of_poses(data.n, 5, seed=0)
    cv, determined = cross_validate(linearise(problem, fit.x, basis, basis_scale(problem, basis)), np.arange(data.n), fold, [0.0])
    squares = 0.0
    for f in range(5):
        train = subset(problem, fold != f)
        x = LevenbergMarquardt().solve(train).x
        squares += np.sum(subset(problem, fold == f).residuals(x) ** 2)
    assert determined[0]
    assert cv[0] == pytest.approx(np.sqrt(squares / data.n), rel=1e-3)


def test_ridge_shrinks_towards_nominal_and_counts_fewer_degrees_of_freedom():
    data = _data(TABLE2, n=30)
    problem = Problem.from_dataset(ROBOT, data)
    basis = identifiable_basis(problem)
    lm = LevenbergMarquardt().solve(problem)
    scale = basis_scale(problem, basis)
    lin = linearise(problem, lm.x, basis, scale)
    dofs = [effective_dof(lin, lam) for lam in (0.0, 1e-6, 1e-3, 1e-1, 1e3)]
    assert dofs[0] == basis.sum() and all(a > b for a, b in zip(dofs, dofs[1:])) and dofs[-1] < 1.0
    tiny = RidgeLeastSquares(1e-14).solve(problem)
    np.testing.assert_allclose(tiny.x, lm.x, atol=1e-7)
    norms = []
    for lam in (1e-4, 1e-2, 1.0):
        x = RidgeLeastSquares(lam).solve(problem).x
        z = scale * x[basis]
        objective = lambda v: np.sum(problem.residuals(v) ** 2) + lam * 3 * data.n * np.sum((scale * v[basis]) ** 2)  # noqa: E731
        assert objective(x) <= objective(lm.x) and objective(x) <= objective(np.zeros_like(x))
        for k in range(3):  # a minimum: no coordinate step lowers it
            e = np.zeros_like(x)
            e[np.flatnonzero(basis)[k]] = 1e-6
            assert objective(x) <= min(objective(x + e), objective(x - e)) + 1e-12
        norms.append(np.linalg.norm(z))
    assert norms[0] > norms[1] > norms[2]


def test_too_few_poses_for_the_folds_is_refused_with_the_minimum():
    with pytest.raises(InputError, match="needs at least 5 poses"):
        select(ROBOT, _data(TABLE2, n=4), folds=5, ridge=None)
    with pytest.raises(InputError, match=r"needs at least \d+ poses"):
        select(ROBOT, _data(TABLE2, n=3), folds=2, ridge=None)  # training folds of 1-2 poses: at most 6 equations, offsets has 5


def test_cli_model_auto_records_the_table_and_fits_the_winner(cli, tmp_path):
    p = np.zeros((6, 6))
    p[1, 4] = 1e-3
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 40, "--noise-mm", 0.01).code == 0
    out = tmp_path / "r.json"
    res = cli("calibrate", data, "--model", "auto", "--out", out)
    assert res.code == 0, res.err
    doc = json.loads(out.read_text())
    sel = doc["model_selection"]
    assert doc["method"] == "lm" and doc["model"] == sel["winner"] and sel["folds"] == 5
    assert {r["model"] for r in sel["table"]} >= {"dh", "dh-hayati", "joint-frames", "dh+compliance"}
    assert "model selection" in res.out and "<- chosen" in res.out
    small = tmp_path / "s.csv"  # leave-one-out refits every model once per pose: 20 poses, not 40
    assert cli("simulate", "--out", small, "--poses", 20, "--noise-mm", 0.01).code == 0
    listing = sorted(p.name for p in tmp_path.iterdir())
    res = cli("models", "--select", small, "--cv", "loo")
    assert res.code == 0 and "leave-one-out" in res.out and "best: --model" in res.out
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # --select writes nothing


@pytest.mark.parametrize(
    "args, message",
    [
        (["--model", "auto", "--method", "pso"], "fits by least squares"),
        (["--ridge", "-1"], "--ridge must be"),
        (["--ridge", "0.01", "--method", "pso-aco"], "fits by least squares"),
        (["--model", "auto", "--cv", "1"], "--cv must be at least 2"),
        (["--model", "auto", "--cv", "10"], "needs at least 10 poses"),
    ],
)
def test_bad_selection_options_are_one_line_errors(cli, tmp_path, args, message):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 8, "--noise-mm", 0.01).code == 0
    res = cli("calibrate", data, *args, "--out", tmp_path / "r.json")
    assert res.code == 2 and res.err.startswith("calsim: error:") and message in res.err and len(res.err.strip().splitlines()) == 1
    assert not (tmp_path / "r.json").exists()


def test_run_model_auto_fits_the_winner_of_its_own_identification_data(cli, tmp_path):
    folder = tmp_path / "run"
    res = cli("run", "--out", folder, "--model", "auto", "--errors", "realistic", "--poses", 40, "--validation-poses", 30,
              "--noise-mm", 0.01, "--no-record", "--quiet")
    assert res.code == 0, res.err
    doc = json.loads((folder / "result.json").read_text())
    rows = {r["model"]: r for r in doc["model_selection"]["table"]}
    assert doc["model"] == doc["model_selection"]["winner"] and doc["method"] == "lm"
    assert doc["model"].startswith("joint-frames")  # a realistic world has base and flange placements no DH model holds
    assert rows[doc["model"]]["cv_rms_mm"] < rows["dh"]["cv_rms_mm"] / 3
    assert doc["misfit"]["p_value"] > 0.01 and rows["dh"]["misfit_p_value"] < 0.01


def test_the_ridge_spares_the_frame_blocks_exactly():
    # _solve with unpenalised columns equals the augmented least squares that penalises only the others
    from calsim.optim.model_selection import _solve

    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(40, 7)), rng.normal(size=40)
    pen = np.array([True, True, False, True, False, True, True])
    for mu in (0.0, 0.3, 30.0):
        w = _solve(a, b, np.array([mu]), pen)[0]
        aug = np.vstack([a, np.sqrt(mu) * np.eye(7)[pen]])
        direct = np.linalg.lstsq(aug, -np.concatenate([b, np.zeros(pen.sum())]), rcond=None)[0]
        assert np.allclose(w, direct, atol=1e-10)


def test_auto_with_the_base_estimated_registers_data_in_another_frame():
    # data turned and shifted: the registration is fitted in every fold and never pulled to the prior
    from calsim.models.transforms import rotation

    data = _data(TABLE2, n=30)
    turn, shift = rotation(np.array([0.3, -0.2, 1.1])), np.array([1500.0, -800.0, 300.0])
    moved = type(data)(data.q_deg, data.points_mm @ turn.T + shift, dict(data.meta, true_error_table=None))
    here = select(ROBOT, data, models=["dh"], folds=5, ridge="auto")
    there = select(ROBOT, moved, models=["dh"], folds=5, ridge="auto", estimate=("base",))
    # the base block (6 columns) takes over dtheta1 and dd1 (2 fewer), and the fit is as good as in the base frame
    assert there.rows[0].identifiable == here.rows[0].identifiable + 4
    assert there.rows[0].cv_rms_mm < 1.5 * here.rows[0].cv_rms_mm
    assert there.rows[0].fit_rms_mm < 1.2 * here.rows[0].fit_rms_mm
