"""Calibration as one call: check the data, identify, validate, report — no printing, no files.

    from calsim.models import load_robot, read_dataset
    from calsim.optim import calibrate
    cal = calibrate(load_robot("kr10-paper"), read_dataset("m.csv"), method="lm")
    cal.parameters["da1"], cal.validation.mean_mm, cal.warnings

``calibrate`` returns a frozen ``Calibration``: the identifier's ``Result`` (scipy-style fields),
the ``Problem`` it solved, the identifiability and uncertainty reports, the validation figures
and the warnings as data, plus ``record``, the typed result.json (optim/records.py;
``cal.record.to_json()`` is the file's content, docs/design.md). The command line (``calsim
calibrate`` / ``run``) is this call plus printing and file writing.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError
from calsim.models.robot import Robot
from calsim.models.threads import single_blas_thread

from .budget import DEFAULT_BUDGET
from .covariance_point import covariance_point, polish_note
from .plausibility import plausibility_warnings
from .identifiability import IdentifiabilityReport
from .idmodels import DEFAULT_MODEL, ModelBase
from .problem import Problem
from .registry import DEFAULT_METHOD, get_method
from .misfit import held_out_at_stated, misfit_test, noise_statement, stated_uncertainty, suggest_models
from .records import CalibrationRecord, Prediction, Validation, json_safe
from .report import calibration_record, check_dataset
from .result import Result
from .robust import inliers
from .uncertainty import Uncertainty, parameter_uncertainty, widen_under_misfit
from .verdict import judge


@dataclass(frozen=True, eq=False)
class Calibration:
    result: Result  # the identifier's result: x, fun, nfev, nit, status, history
    problem: Problem  # nominal robot + identification data (+ estimated frame blocks)
    identifiability: IdentifiabilityReport  # rank, identifiable basis, dependencies at the nominal model
    uncertainty: Uncertainty  # covariance of the identifiable quantities at a least-squares optimum (the result, or a least-squares polish of it)
    record: CalibrationRecord  # what result.json serialises (optim/records.py)
    warnings: tuple[str, ...] = ()  # things the user should know; never printed here

    @property
    def x(self) -> np.ndarray:
        """(P,) identified parameter vector (the errors, plus frame blocks when estimated)."""
        return self.result.x

    @property
    def parameters(self) -> dict[str, float]:
        """Every identified parameter by name (units in the name's block: mm lengths, rad angles)."""
        return dict(self.record.parameters)

    @property
    def validation(self) -> Validation | None:
        """Held-out figures (mean / rms / max mm, predicted error, truth when simulated), if validated."""
        return self.record.validation

    def predict(self, q_deg: np.ndarray) -> np.ndarray:
        """(N, 3) calibrated target positions, mm, at joint angles q_deg (N, J), degrees (mm for prismatic joints)."""
        robot = self.problem.robot
        q = robot.q_from_file(np.atleast_2d(np.asarray(q_deg, float)))
        holder = Dataset(robot.q_to_file(q), np.zeros((len(q), 3)), {"joint_units": list(robot.joint_units)} if robot.has_prismatic else {})
        return self.problem.for_dataset(holder).predict(self.x)


def prepare(
    robot: Robot, dataset: Dataset, *, estimate: tuple[str, ...] = (), bounds=None, model: str | ModelBase = DEFAULT_MODEL, fix=None, free=None
) -> tuple[Problem, IdentifiabilityReport, list[str]]:
    """The identification problem of ``dataset``, after the checks: (problem, identifiability, warnings).

    ``model``: a registered identification model's name or a built model (optim/idmodels; build one
    with ``build_model(name, robot, meta=dataset.meta, payload_kg=..., mass_scale=...)`` to set
    the compliance options). ``fix`` / ``free``: glob patterns over the model's parameter names
    held at nominal / searched (optim/selection.py). Raises InputError for data no identifier can use (too few poses,
    metres for millimetres, ...) and for a model that does not apply to the robot.
    """
    problem = Problem.from_dataset(robot, dataset, estimate=tuple(estimate), bounds=bounds, model=model, fix=fix, free=free)
    report, warnings = check_dataset(problem, dataset)
    return problem, report, warnings


def identify(
    problem: Problem, method: str, seed: int, callback: Callable[[int, float], None] | None = None, budget: int | None = DEFAULT_BUDGET
) -> Result:
    """Run one registered identifier on ``problem`` with its own seeded generator.

    ``budget``: fitness evaluations for the global methods (optim/budget.py); None: their configured iterations.
    """
    entry = get_method(method)
    return entry.identifier.solve(problem, rng=np.random.default_rng(seed), callback=callback, method=entry.name, budget=budget)


def calibrate(
    robot: Robot,
    dataset: Dataset,
    *,
    method: str = DEFAULT_METHOD,
    seed: int = 0,
    validation: Dataset | None = None,
    estimate: tuple[str, ...] = (),
    bounds=None,
    callback: Callable[[int, float], None] | None = None,
    extra: dict | None = None,
    model: str | ModelBase = DEFAULT_MODEL,
    budget: int | None = DEFAULT_BUDGET,
    prepared: tuple | None = None,
    fix=None,
    free=None,
    noise_mm: float | None = None,
    ridge: float = 0.0,
) -> Calibration:
    """Identify the errors of ``robot`` from ``dataset`` with a registered ``method``.

    robot: the nominal robot (tool offset included); dataset: measured poses (joint angles in
    degrees, target positions in the robot base frame, mm). ``validation``: held-out data to
    validate on. ``estimate``: frame blocks identified with the errors, a subset of ('base',
    'tool'). ``bounds``: (lower, upper) search box for bounded methods (default the model's; the
    seed's for ``dh``). ``model``: the identification model, as in ``prepare``.
    ``callback(iteration, best_fitness_mm)``: progress. ``extra``: entries added to the document.
    ``budget``: fitness evaluations a global method may spend (default 40,000, the seed's 200 x
    200); None runs its configured iterations (the paper's 200 particles x 200 iterations).
    ``fix`` / ``free``: glob patterns ('dalpha*,dd6' or a list) over the model's parameter names:
    the parameters held at nominal / searched (optim/selection.py); frame blocks stay free.
    ``prepared``: what ``prepare`` returned for these inputs, when the caller has checked them already
    (the command line does, before it opens a recording), so the checks do not run twice.
    ``noise_mm``: the measurement noise sigma per axis the user states (mm, > 0), for the misfit
    test (optim/misfit.py); default the dataset's sigma column, else its sidecar's noise.
    ``ridge``: lambda >= 0 of a ridge towards the nominal model (optim/model_selection.py; method
    ``lm`` only); 0, the default, is plain least squares.
    Same inputs and seed give the same result, bit for bit.
    """
    get_method(method)  # unknown method: fail before any work
    statement, noise_note = noise_statement(dataset, noise_mm)  # a bad stated sigma: fail before any work
    with single_blas_thread():  # one BLAS thread at any size: a second waits for a busy core (models/threads.py, docs/budgets.md)
        return _calibrate(robot, dataset, method, seed, validation, estimate, bounds, callback, extra, model, budget, prepared,
                          fix, free, ridge, statement, noise_note)


def _calibrate(robot, dataset, method, seed, validation, estimate, bounds, callback, extra, model, budget, prepared,
               fix, free, ridge, statement, noise_note) -> Calibration:
    if prepared is None:
        prepared = prepare(robot, dataset, estimate=estimate, bounds=bounds, model=model, fix=fix, free=free)
    problem, report, warnings = prepared
    if ridge:
        if not (np.isfinite(ridge) and ridge > 0) or get_method(method).name != "lm":
            raise InputError(f"a ridge (here {ridge!r}) needs --method lm and a finite lambda > 0")
        from .ridge import RidgeLeastSquares

        result = RidgeLeastSquares(float(ridge)).solve(problem, callback=callback, method=method)
    else:
        result = identify(problem, method, seed, callback, budget)
    if not (np.isfinite(result.fun) and np.all(np.isfinite(result.x))):
        raise InputError(f"{method} ended with non-finite values (fitness {result.fun}); the data are outside any range it can fit")
    warnings = [*warnings, *bounds_warning(problem, result, method)]
    fit = inliers(problem, result)
    x_cov, polish = covariance_point(fit, result, method)  # a least-squares optimum (optim/covariance_point.py)
    uncertainty = parameter_uncertainty(fit, x_cov)
    if polish is not None:
        uncertainty = replace(uncertainty, notes=(*uncertainty.notes, polish_note(method, polish)))
    if dataset.columns:  # read from a file: which of its columns, in which units (models/columns.py)
        extra = {"columns": dataset.columns, **(extra or {})}
    record = calibration_record(
        result, problem, seed=seed, identifiability=report, validation=validation,
        truth=dataset.true_error_table, extra=extra, uncertainty=uncertainty, n_targets=dataset.n_targets,
    )
    implausible = plausibility_warnings(problem, result.x, record.identified)
    if not implausible and polish is not None:  # a swarm cannot leave its box; its least-squares polish can
        implausible = plausibility_warnings(problem, x_cov, record.identified, " at the least-squares optimum near the answer")
    warnings += implausible
    record, _ = with_misfit(record, problem, fit, result, uncertainty, statement, noise_note, dataset, validation)
    verdict = judge(  # the one conclusion (optim/verdict.py); it replaces the misfit test's own warning
        record.misfit, method=get_method(method).name, least_squares=polish is None, regularised=bool(ridge), n_poses=problem.n_poses, polish=polish,
        on_bounds=tuple(on_bounds(problem, result, method)), suggestion=suggest_models(problem.model.name), implausible=bool(implausible),
    )
    changes: dict = {"warnings": tuple(warnings), "verdict": json_safe(verdict.to_dict())}  # as printed by the command line (absent from the file when there are none)
    if polish is not None:
        changes["uncertainty"] = {**record.uncertainty, "evaluated_at": json_safe(polish)}
        if record.validation is not None:  # what the covariance predicts belongs to the polish, not to the method's answer
            at = "the least-squares optimum (uncertainty.evaluated_at), not the method's answer"
            changes["validation"] = replace(record.validation, predicted=replace(record.validation.predicted, at=at))
    return Calibration(result, problem, report, uncertainty, replace(record, **changes), tuple(warnings))


def with_misfit(record, problem, fitted, result, uncertainty, statement, noise_note, dataset, validation) -> tuple[CalibrationRecord, list[str]]:
    """``record`` with the misfit test (``misfit``) and the stated-sigma prediction; its warning, if any."""
    robust = fitted is not problem
    if statement is not None and robust:
        keep = np.ones(problem.n_poses, bool)
        keep[result.robust["discounted"]] = False
        statement = statement.subset(keep)
    misfit = misfit_test(
        fitted, result.x, uncertainty.basis, statement, note=noise_note if statement is None else "",
        suggestion=suggest_models(problem.model.name), meta=dataset.meta, robust=robust,
    )
    record = replace(record, misfit=json_safe(misfit.to_dict()))
    if statement is not None and validation is not None and record.validation is not None:
        at_stated = stated_uncertainty(uncertainty, fitted, statement)
        if at_stated is not None:
            stated = Prediction.from_json(json_safe(held_out_at_stated(problem, result.x, validation, at_stated)))
            held_out = replace(
                record.validation,
                predicted=replace(record.validation.predicted, parameter_sigma="sigma-hat: estimated from the identification residuals"),
                predicted_at_stated_sigma=replace(stated, parameter_sigma=f"stated: {statement.source}"),
            )
            record = replace(record, validation=held_out)
    record = replace(record, validation=widen_under_misfit(record.validation, record.misfit))  # a flagged fit's ranges: wider
    return record, [misfit.warning] if misfit.warning else []


def on_bounds(problem: Problem, result: Result, method: str) -> list[str]:
    """Names of the free parameters a bounded search (swarm, global) left on its box; [] for other methods."""
    if get_method(method).family not in ("swarm", "global"):
        return []
    span = problem.upper - problem.lower
    on_wall = problem.free & ((result.x - problem.lower <= 1e-6 * span) | (problem.upper - result.x <= 1e-6 * span))
    return [n for n, w in zip(problem.names, on_wall) if w]


def bounds_warning(problem: Problem, result: Result, method: str) -> list[str]:
    """A bounded search that ends on its walls has probably been cut short by them."""
    names = on_bounds(problem, result, method)
    if not names:
        return []
    return [
        f"{len(names)} parameters ended on the search bounds ({', '.join(names)}); the errors may be larger than "
        "the box: widen it with --bound-mm / --bound-rad, or use --method lm"
    ]
