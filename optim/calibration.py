"""Calibration as one call: check the data, identify, validate, report — no printing, no files.

    from calsim.models import load_robot, read_dataset
    from calsim.optim import calibrate
    cal = calibrate(load_robot("kr10-paper"), read_dataset("m.csv"), method="lm")
    cal.parameters["da1"], cal.validation, cal.warnings

``calibrate`` returns a frozen ``Calibration``: the identifier's ``Result`` (scipy-style fields),
the ``Problem`` it solved, the identifiability and uncertainty reports, the validation figures
and the warnings as data, plus ``document``, the result.json content (docs/design.md). The
command line (``calsim calibrate`` / ``run``) is this call plus printing and file writing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from calsim.models.dataset import Dataset
from calsim.models.exceptions import InputError
from calsim.models.robot import Robot
from calsim.models.threads import SMALL_ROWS, single_blas_thread

from .budget import DEFAULT_BUDGET
from .identifiability import IdentifiabilityReport
from .idmodels import DEFAULT_MODEL, ModelBase
from .problem import Problem
from .registry import DEFAULT_METHOD, get_method
from .report import check_dataset, result_document
from .result import Result
from .robust import inliers
from .uncertainty import Uncertainty, parameter_uncertainty


@dataclass(frozen=True, eq=False)
class Calibration:
    result: Result  # the identifier's result: x, fun, nfev, nit, status, history
    problem: Problem  # nominal robot + identification data (+ estimated frame blocks)
    identifiability: IdentifiabilityReport  # rank, identifiable basis, dependencies at the nominal model
    uncertainty: Uncertainty  # covariance of the identifiable quantities at the result
    document: dict  # result.json content, JSON-ready
    warnings: tuple[str, ...] = ()  # things the user should know; never printed here

    @property
    def x(self) -> np.ndarray:
        """(P,) identified parameter vector (the errors, plus frame blocks when estimated)."""
        return self.result.x

    @property
    def parameters(self) -> dict[str, float]:
        """Every identified parameter by name (units in the name's block: mm lengths, rad angles)."""
        return dict(self.document["parameters"])

    @property
    def validation(self) -> dict | None:
        """Held-out figures (mean / rms / max mm, predicted error, truth when simulated), if validated."""
        return self.document.get("validation")

    def predict(self, q_deg: np.ndarray) -> np.ndarray:
        """(N, 3) calibrated target positions, mm, at joint angles q_deg (N, J), degrees."""
        q = np.radians(np.atleast_2d(np.asarray(q_deg, float)))
        holder = Dataset(np.degrees(q), np.zeros((len(q), 3)), {})
        return self.problem.for_dataset(holder).predict(self.x)


def prepare(
    robot: Robot, dataset: Dataset, *, estimate: tuple[str, ...] = (), bounds=None, model: str | ModelBase = DEFAULT_MODEL
) -> tuple[Problem, IdentifiabilityReport, list[str]]:
    """The identification problem of ``dataset``, after the checks: (problem, identifiability, warnings).

    ``model``: a registered identification model's name or a built model (optim/idmodels; build one
    with ``build_model(name, robot, meta=dataset.meta, payload_kg=..., mass_scale=...)`` to set
    the compliance options). Raises InputError for data no identifier can use (too few poses,
    metres for millimetres, ...) and for a model that does not apply to the robot.
    """
    problem = Problem.from_dataset(robot, dataset, estimate=tuple(estimate), bounds=bounds, model=model)
    report, warnings = check_dataset(problem, dataset)
    return problem, report, warnings


def identify(
    problem: Problem, method: str, seed: int, callback: Callable[[int, float], None] | None = None, budget: int | None = DEFAULT_BUDGET
) -> Result:
    """Run one registered identifier on ``problem`` with its own seeded generator.

    ``budget``: fitness evaluations for the global methods (optim/budget.py); None: their configured iterations.
    """
    entry = get_method(method)
    return entry.identifier.solve(problem, rng=np.random.default_rng(seed), callback=callback, method=method, budget=budget)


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
    ``prepared``: what ``prepare`` returned for these inputs, when the caller has checked them already
    (the command line does, before it opens a recording), so the checks do not run twice.
    Same inputs and seed give the same result, bit for bit.
    """
    get_method(method)  # unknown method: fail before any work
    with single_blas_thread(3 * dataset.n <= SMALL_ROWS):  # small problems: one BLAS thread, same numbers (models/threads.py)
        return _calibrate(robot, dataset, method, seed, validation, estimate, bounds, callback, extra, model, budget, prepared)


def _calibrate(robot, dataset, method, seed, validation, estimate, bounds, callback, extra, model, budget, prepared) -> Calibration:
    if prepared is None:
        prepared = prepare(robot, dataset, estimate=estimate, bounds=bounds, model=model)
    problem, report, warnings = prepared
    result = identify(problem, method, seed, callback, budget)
    if not (np.isfinite(result.fun) and np.all(np.isfinite(result.x))):
        raise InputError(f"{method} ended with non-finite values (fitness {result.fun}); the data are outside any range it can fit")
    warnings = [*warnings, *bounds_warning(problem, result, method)]
    uncertainty = parameter_uncertainty(inliers(problem, result), result.x)
    doc = result_document(
        result, problem, seed=seed, identifiability=report, validation=validation,
        truth=dataset.true_error_table, extra=extra, uncertainty=uncertainty, n_targets=dataset.n_targets,
    )
    return Calibration(result, problem, report, uncertainty, doc, tuple(warnings))


def bounds_warning(problem: Problem, result: Result, method: str) -> list[str]:
    """A bounded search that ends on its walls has probably been cut short by them."""
    if get_method(method).family not in ("swarm", "global"):
        return []
    span = problem.upper - problem.lower
    on_wall = problem.free & ((result.x - problem.lower <= 1e-6 * span) | (problem.upper - result.x <= 1e-6 * span))
    if not on_wall.any():
        return []
    names = [n for n, w in zip(problem.names, on_wall) if w]
    return [
        f"{len(names)} parameters ended on the search bounds ({', '.join(names)}); the errors may be larger than "
        "the box: widen it with --bound-mm / --bound-rad, or use --method lm"
    ]
