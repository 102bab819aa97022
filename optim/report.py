"""The result document (result.json, docs/design.md) and the checks run on a dataset before identifying."""

from __future__ import annotations

import math
from importlib.metadata import PackageNotFoundError, version

import numpy as np

from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError

from .identifiability import IdentifiabilityReport, analyse, identifiable_error, structural_configurations
from .metrics import error_stats, true_positions, validation_report
from .problem import Problem
from .result import Result
from .uncertainty import measurement_sigma, parameter_uncertainty

UNITS_RATIO_LIMIT = 0.02  # measured points this much smaller than the model's: metres, not mm
MAX_DISTANCE_MM = 1.0e6  # measured points beyond 1 km from the base measure no robot
MAX_JOINT_DEG = 3600.0  # joint readings beyond ten turns are no joint angles


def calsim_version() -> str:
    try:
        return version("calsim")
    except PackageNotFoundError:
        return "unknown"


def check_dataset(problem: Problem, dataset: Dataset) -> tuple[IdentifiabilityReport, list[str]]:
    """Reject data no identifier can use; return the identifiability report and any warnings."""
    warnings = []
    slides = np.asarray(problem.robot.prismatic, bool)
    turns = float(np.max(np.abs(dataset.q_deg[:, ~slides]), initial=0.0))
    if turns > MAX_JOINT_DEG:
        raise InputError(f"joint angles reach {turns:.3g} deg, beyond {MAX_JOINT_DEG:g} deg: not joint readings in degrees")
    check_slide_units(problem.robot, np.asarray(dataset.q_deg)[:, slides])
    zero = np.zeros(problem.n_params)
    model_reach = float(np.median(np.linalg.norm(problem.predict(zero).reshape(-1, 3), axis=1)))
    with np.errstate(over="ignore"):  # points near the float limit: the distance check below says so
        data_reach = float(np.median(np.linalg.norm(problem.measured, axis=1)))
    if not math.isfinite(data_reach):
        pass  # beyond any unit slip
    elif data_reach < UNITS_RATIO_LIMIT * model_reach:
        raise InputError(
            f"measured points lie about {model_reach / max(data_reach, 1e-12):.0f}x closer to the base than the nominal "
            "model puts them: they look like metres; the CSV needs millimetres (pass --units m if they are metres)"
        )
    elif data_reach > model_reach / UNITS_RATIO_LIMIT:
        raise InputError(
            f"measured points lie about {data_reach / max(model_reach, 1e-12):.0f}x farther from the base than the nominal "
            "model puts them: they look 1000x too large (millimetres read as metres? check --units)"
        )
    far = float(np.max(np.abs(dataset.points_mm), initial=0.0))
    if far > MAX_DISTANCE_MM:
        raise InputError(f"measured points lie up to {far:.3g} mm from the base, beyond {MAX_DISTANCE_MM:g} mm: not a measurement of this robot")
    nominal = problem.position_errors(zero)
    limits = problem.robot.limits
    outside = np.any((problem.poses.q < limits[:, 0] - 1e-9) | (problem.poses.q > limits[:, 1] + 1e-9), axis=1)
    if outside.any():
        warnings.append(f"{int(outside.sum())} of {dataset.n} poses have joint angles outside the robot's limits")
    if np.median(nominal) > 100.0:
        warnings.append(
            f"the nominal model is {np.median(nominal):.0f} mm (median) from the measurements: check the robot file, "
            "its joint conventions and the base frame"
        )
    report = free_analysis(problem, problem.nominal_jacobian)
    structural = structural_rank(problem)
    if 3 * dataset.n <= structural:
        raise InputError(
            f"{dataset.n} poses give {3 * dataset.n} equations for the {structural} parameters this robot's "
            f"positions can identify; use at least {structural // 3 + 1} poses"
        )
    if report.rank < structural:
        raise InputError(rank_message(dataset, report.rank, structural))
    return report, warnings


def check_slide_units(robot, slides_mm: np.ndarray) -> None:
    """A prismatic joint's readings far inside or far beyond its range: metres for millimetres, or the reverse.

    slides_mm (N, S): the readings of the robot's prismatic joints, mm. Compared, as the points
    are, with UNITS_RATIO_LIMIT: the largest reading against the largest end of the joint's range.
    """
    for column, j in enumerate(np.flatnonzero(robot.prismatic)):
        reach = float(np.max(np.abs(robot.limits[j])))
        seen = float(np.max(np.abs(slides_mm[:, column]), initial=0.0))
        name = robot.joint_names[j]
        if reach <= 0 or seen == 0:
            continue
        if seen < UNITS_RATIO_LIMIT * reach:
            raise InputError(
                f"prismatic joint {name} reads at most {seen:.3g} mm against a range up to {reach:.4g} mm: "
                "the readings look like metres; pass --units m if they are metres"
            )
        if seen > reach / UNITS_RATIO_LIMIT:
            raise InputError(
                f"prismatic joint {name} reads up to {seen:.4g} mm against a range up to {reach:.4g} mm: "
                "the readings look 1000x too large (millimetres read as metres? check --units)"
            )


def rank_message(dataset: Dataset, rank: int, structural: int) -> str:
    """Why poses that are numerous enough still cannot identify what the robot allows."""
    distinct = len(np.unique(dataset.q_deg, axis=0))
    needed = structural // 3 + 1
    head = f"the {dataset.n} poses give rank {rank} of the {structural} parameters this robot's positions can identify"
    if distinct < needed:
        return f"{head}: they hold only {distinct} distinct pose(s); add at least {needed - distinct} more distinct poses"
    return f"{head}: the poses do not move the joints enough to separate the parameters; add poses that vary every joint"


def free_analysis(problem: Problem, jacobian: np.ndarray) -> IdentifiabilityReport:
    """The identifiability report of the free parameters (all of them unless --fix / --free held some)."""
    if problem.free.all():
        return analyse(jacobian, problem.names, problem.length_mask)
    jac = np.asarray(jacobian).reshape(-1, problem.n_params)[:, problem.free]
    return analyse(jac, [n for n, f in zip(problem.names, problem.free) if f], problem.length_mask[problem.free])


def structural_rank(problem: Problem) -> int:
    """Rank the arm's geometry allows at all, for the problem's model and free parameters (estimated frames count)."""
    q = structural_configurations(problem.robot)
    return free_analysis(problem, problem.jacobian_at(q)).rank


def result_document(
    result: Result,
    problem: Problem,
    *,
    seed: int,
    identifiability: IdentifiabilityReport,
    validation: Dataset | None = None,
    truth: np.ndarray | None = None,
    extra: dict | None = None,
    uncertainty=None,
    n_targets: int = 1,
) -> dict:
    """The result.json content (docs/design.md), JSON-ready.

    ``n_targets``: targets measured per pose; ``n_poses`` counts joint configurations, ``n_rows``
    the measured points (pose x target), the rows of the residual and of ``robust.discounted``.

    Beyond docs/design.md's keys: ``model`` (the identification model's name) and ``model_description``
    (its parameters, units, bounds; optim/idmodels), ``parameters`` (every entry of x by name, frame blocks included),
    ``frames`` (when base / tool frames were estimated), ``uncertainty`` (optim/uncertainty.py:
    standard deviations and 95 % intervals of the identifiable quantities, at x on the
    identifiable basis, for every method) and ``validation.predicted`` (the held-out error that
    uncertainty predicts, to compare with the validation figures beside it).
    """
    stats = error_stats(problem.position_errors(result.x))
    searched = result.identified if result.identified is not None else problem.free
    # what the data determine among what the method searched: a swarm moves all 24, but the
    # dependent ones only drift along directions the measurements cannot see
    identified = searched & np.isin(problem.names, identifiability.identifiable)  # the report may cover the free ones only
    unc = parameter_uncertainty(problem, result.x) if uncertainty is None else uncertainty
    table = problem.model.error_table(problem.model_part(result.x))
    doc = {
        "method": result.method,
        "model": problem.model.name,
        "seed": seed,
        "config": result.config,
        **({"error_table": np.asarray(table).tolist()} if table is not None else {}),  # DH-table models only
        "fitness_mm": float(result.fun),  # the identifier's own eq. (1), so the history ends exactly on it
        "mean_mm": stats["mean_mm"],
        "rms_mm": stats["rms_mm"],
        "max_mm": stats["max_mm"],
        "n_poses": problem.n_poses // n_targets,
        "n_targets": n_targets,
        "n_rows": problem.n_poses,
        "parameters": dict(zip(problem.names, np.asarray(result.x, float).tolist())),
        "identified": [n for n, k in zip(problem.names, identified) if k],
        "not_identified": [n for n, k in zip(problem.names, identified) if not k],
        "searched": [n for n, k in zip(problem.names, searched) if k],
        "model_description": problem.model.describe(),
        "identifiability": identifiability.to_dict(),
        "uncertainty": unc.to_dict(),
        "history": result.history.best.tolist(),
        "history_mean": result.history.mean.tolist(),
        "nfev": result.nfev,
        "nit": result.nit,
        "status": result.status.name,
        "message": result.message,
        "wall_s": result.wall_s,
        "calsim_version": calsim_version(),
    }
    if problem.selection:
        doc["selection"] = problem.selection  # --fix / --free: the patterns and the parameters held at nominal
    if problem.frames.n_extra:
        doc["frames"] = problem.frames.describe(problem.model, result.x)
    if result.history.pheromone is not None:
        doc["history_pheromone"] = result.history.pheromone.tolist()
    if result.history.diversity is not None:
        doc["history_diversity"] = result.history.diversity.tolist()
    if result.history.nfev is not None:
        doc["history_nfev"] = result.history.nfev.tolist()  # cumulative evaluations at each history entry
    if result.robust is not None:
        doc["robust"] = result.robust
    if validation is not None:
        doc["validation"] = _validation(problem, result.x, validation, unc)
    if truth is not None and not problem.frames.n_extra and problem.model.name == "dh":
        # with estimated frames the sidecar's DH truth alone does not define the true quantities
        doc["parameter_error"] = identifiable_error(
            result.x, np.asarray(truth, float).reshape(-1), problem.nominal_jacobian, problem.length_mask, names=problem.names
        )
    doc.update(extra or {})
    return _json_safe(doc)


def _validation(problem: Problem, x: np.ndarray, validation: Dataset, unc) -> dict:
    """Held-out statistics (metrics.validation_report) with the prediction of the uncertainty beside them."""
    held_out = problem.for_dataset(validation)
    if problem.frames.n_extra or problem.model.name != "dh":
        stats = error_stats(held_out.position_errors(x))
        stats.pop("fitness_mm")
        truth = None if problem.frames.n_extra else true_positions(problem.robot, validation)  # base frame only
        if truth is not None:  # any model against the simulated world's true positions
            t = error_stats(np.linalg.norm(held_out.predict(x) - truth, axis=1))
            stats["truth"] = {"mean_mm": t["mean_mm"], "rms_mm": t["rms_mm"], "max_mm": t["max_mm"]}
    else:
        stats = validation_report(problem.robot, x, validation)
    jac = held_out.jacobian(x).reshape(held_out.n_poses, 3, -1)  # the held-out rows' own targets
    noise = measurement_sigma(validation.meta)
    assumed = unc.sigma_mm if noise is None else noise
    predicted = unc.predict(jac, noise_mm=assumed)
    predicted["noise_source"] = "validation sidecar" if noise is not None else "sigma estimated on the identification set"
    predicted["truth"] = {k: v for k, v in unc.predict(jac).items() if k != "noise_mm"}
    stats["predicted"] = predicted
    return stats


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    return value
