"""The calibration record (result.json, docs/design.md; optim/records.py) and the checks run on a dataset before identifying."""

from __future__ import annotations

import math
from importlib.metadata import PackageNotFoundError, version

import numpy as np

from calsim.models.dataset import Dataset
from calsim.files.exceptions import InputError
from calsim.models.transforms import rotation_angles

from .identifiability import IdentifiabilityReport, analyse, identifiable_error, structural_configurations
from .metrics import error_stats, true_positions, validation_report
from .problem import Problem
from .records import CalibrationRecord, ErrorFigures, PredictedFigures, Prediction, Validation, json_safe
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


def calibration_record(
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
) -> CalibrationRecord:
    """The calibration's record (result.json, docs/design.md; optim/records.py).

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
    history = result.history
    optional = lambda value: None if value is None else tuple(json_safe(value))  # noqa: E731
    names = lambda mask: tuple(n for n, k in zip(problem.names, mask) if k)  # noqa: E731
    parameter_error = None
    if truth is not None and not problem.frames.n_extra and problem.model.name == "dh":
        # with estimated frames the sidecar's DH truth alone does not define the true quantities
        parameter_error = identifiable_error(
            result.x, np.asarray(truth, float).reshape(-1), problem.nominal_jacobian, problem.length_mask, names=problem.names
        )
    return CalibrationRecord(
        method=result.method,
        model=problem.model.name,
        seed=seed,
        config=json_safe(result.config),
        error_table=None if table is None else tuple(tuple(row) for row in json_safe(np.asarray(table))),  # DH-table models only
        fitness_mm=json_safe(float(result.fun)),  # the identifier's own eq. (1), so the history ends exactly on it
        mean_mm=json_safe(stats["mean_mm"]),
        rms_mm=json_safe(stats["rms_mm"]),
        max_mm=json_safe(stats["max_mm"]),
        n_poses=problem.n_poses // n_targets,
        n_targets=n_targets,
        n_rows=problem.n_poses,
        parameters=dict(zip(problem.names, json_safe(np.asarray(result.x, float)))),
        identified=names(identified),
        not_identified=names(~identified),
        searched=names(searched),
        model_description=json_safe(problem.model.describe()),
        identifiability=json_safe(identifiability.to_dict()),
        uncertainty=json_safe(unc.to_dict()),
        history=tuple(json_safe(history.best)),
        history_mean=tuple(json_safe(history.mean)),
        nfev=int(result.nfev),
        nit=int(result.nit),
        status=result.status.name,
        message=result.message,
        wall_s=json_safe(result.wall_s),
        calsim_version=calsim_version(),
        selection=json_safe(problem.selection) if problem.selection else None,  # --fix / --free: the patterns and the parameters held at nominal
        frames=json_safe(frames_block(problem, result.x)) if problem.frames.n_extra else None,
        history_pheromone=optional(history.pheromone),
        history_diversity=optional(history.diversity),
        history_nfev=optional(history.nfev),  # cumulative evaluations at each history entry
        robust=json_safe(result.robust),
        validation=None if validation is None else held_out_validation(problem, result.x, validation, unc),
        parameter_error=json_safe(parameter_error),
        extra=json_safe(dict(extra or {})),
    )


def frames_block(problem: Problem, x: np.ndarray) -> dict:
    """result.json's ``frames``: the estimated blocks, and for full-pose rows the probe's orientation in DH frame J."""
    out = problem.frames.describe(problem.model, x)
    if problem.full_pose is not None and "tool" in out:
        turn = problem.probe_rotation(x)
        out["tool"] = {**out["tool"], "probe_rotation": turn.tolist(), "probe_rpy_deg": np.degrees(rotation_angles(turn)).tolist(),
                       "probe_rotation_prior": problem.full_pose.tool_rotation.tolist()}
    return out


def held_out_validation(problem: Problem, x: np.ndarray, validation: Dataset, unc) -> Validation:
    """Held-out statistics (metrics.validation_report) with the prediction of the uncertainty beside them."""
    held_out = problem.for_dataset(validation)
    if problem.frames.n_extra or problem.model.name != "dh":
        stats = error_stats(held_out.position_errors(x))
        truth = None if problem.frames.n_extra else true_positions(problem.robot, validation)  # base frame only
        if truth is not None:  # any model against the simulated world's true positions
            stats["truth"] = error_stats(np.linalg.norm(held_out.predict(x) - truth, axis=1))
    else:
        stats = validation_report(problem.robot, x, validation)
    jac = held_out.position_jacobian(x)  # the held-out rows' own targets
    noise = measurement_sigma(validation.meta)
    assumed = unc.sigma_mm if noise is None else noise
    predicted = prediction(unc, jac, assumed, "validation sidecar" if noise is not None else "sigma estimated on the identification set")
    truth = stats.get("truth")
    return Validation(
        json_safe(stats["mean_mm"]), json_safe(stats["rms_mm"]), json_safe(stats["max_mm"]), n=int(stats["n"]),
        truth=None if truth is None else ErrorFigures.from_json(json_safe(truth)), predicted=predicted,
        rot_rms_deg=None if held_out.full_pose is None else json_safe(float(np.degrees(np.sqrt(np.mean(held_out.rotation_errors(x) ** 2))))),
    )


def prediction(unc, jac: np.ndarray, noise_mm: float | None, noise_source: str, parameter_sigma: str | None = None) -> Prediction:
    """What ``unc`` predicts on held-out rows with Jacobian ``jac`` (N, 3, P): with noise ``noise_mm`` and against the truth."""
    with_noise = json_safe(unc.predict(jac, noise_mm=noise_mm))
    figures = PredictedFigures.from_json(with_noise)
    return Prediction(
        figures.mean_mm, figures.rms_mm, figures.max_mm, figures.mean_mm_5_95, noise_mm=with_noise["noise_mm"],
        noise_source=noise_source, truth=PredictedFigures.from_json(json_safe(unc.predict(jac))), parameter_sigma=parameter_sigma,
    )
