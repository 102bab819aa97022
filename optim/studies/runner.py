"""One study run, start to finish: simulate the campaign, identify, score. A pure function of the Run.

Runs execute in worker processes (a local pool or Dask workers), so everything here is plain
data in and a plain dict out. Per process, the robot, the world, the held-out set and the
mismatch fit are cached: runs that differ only in noise, pose count or method share them, and a
cache hit changes nothing but the wall time.

The arm measured is the run's World (``spec.world_of``): for the DH-only error sets (table2,
zero, random) it is the nominal robot plus the error table, as before; ``realistic`` adds base,
joint-frame and flange placement errors no DH table holds (docs/world.md).
"""

from __future__ import annotations

import time
from functools import lru_cache

import numpy as np

from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.models.error_sets import length_mask
from calsim.models.threads import limited_kernel_threads, single_blas_thread
from calsim.optim.identifiability import identifiable_error
from calsim.optim.local import LevenbergMarquardt, identifiable_basis
from calsim.optim.misfit import misfit_test, noise_statement
from calsim.optim.metrics import error_stats, position_errors
from calsim.optim.problem import Problem
from calsim.optim.idmodels import DEFAULT_MODEL
from calsim.optim.registry import get_method
from calsim.optim.result import StopReason
from calsim.optim.robust import inliers
from calsim.optim.uncertainty import parameter_uncertainty
from calsim.sim.joint_effects import JointEffects
from calsim.sim.noise import IsotropicNoise, TrackerNoise
from calsim.sim.campaign import simulate
from calsim.sim.tracker import TrackerPlacement

from calsim.optim.studies.records import RunRow
from calsim.optim.studies.spec import Run, derived_seed, noise_model, robot_for, targets_for, world_of

ERROR_TEXT_LIMIT = 300  # characters of an exception message kept in the results file


def effects_of(run: Run) -> JointEffects:
    model = run.compliance_model
    compliance = None if model is None else model.with_payload(float(run.param("payload_kg")))
    return JointEffects(float(run.param("encoder_step_deg")), float(run.param("backlash_deg")), compliance)


@lru_cache(maxsize=16)
def _robot(robot_name: str, tool: str):
    return robot_for(robot_name, tool)


@lru_cache(maxsize=16)
def _world(robot_name: str, tool: str, errors: str):
    return world_of(errors, _robot(robot_name, tool))


@lru_cache(maxsize=16)
def _held_out(robot_name: str, tool: str, errors: str, effects: JointEffects, seed: int, n: int, margin_deg: float) -> Dataset:
    """Noise-free held-out campaign: points are where the arm really is, angles what it records."""
    return simulate(_world(robot_name, tool, errors), n_poses=n, noise=IsotropicNoise(0.0), seed=seed, margin_deg=margin_deg, effects=effects, targets_mm=targets_for(tool))


def mismatch_mm(run: Run, effects: JointEffects, held_out: Dataset) -> float:
    """Held-out mean error that no calibration of the DH model can remove, mm.

    DH-only world: the error of the true DH table itself, i.e. of a perfect geometric calibration
    (only non-geometric joint effects are left). Any other world has no true DH table: the figure
    is the held-out error of the best DH fit to noise-free data of the run's identification
    poses (``_best_dh_fit_mismatch``), which also holds the share of the joint effects a fit cannot absorb.
    """
    world = _world(run.param("robot"), run.param("tool_offset_mm"), run.param("errors"))
    if world.is_dh_only:
        truth = world.dh_errors.reshape(-1)
        poses = kinematics.prepare_poses(world.robot, held_out.q, held_out.targets_mm)  # several targets: each row's own
        return float(np.linalg.norm(kinematics.positions(world.robot, truth, poses) - held_out.points_mm, axis=1).mean())
    return _best_dh_fit_mismatch(
        run.param("robot"), run.param("tool_offset_mm"), run.param("errors"), effects,
        int(run.param("poses")), run.data_seed, derived_seed(run.data_seed, "validation"), run.validation_poses, run.margin_deg,
    )


@lru_cache(maxsize=64)
def _best_dh_fit_mismatch(robot_name: str, tool: str, errors: str, effects: JointEffects, poses: int, data_seed: int,
                          held_out_seed: int, validation_poses: int, margin_deg: float) -> float:
    """Held-out mean error of the LM fit to a noise-free simulate of the run's own poses, mm.

    The poses are the run's: the pose stream of a campaign does not depend on its noise
    (sim/campaign.campaign_rngs). Least squares on exact data is the best DH description of the
    world on these poses; what it leaves on the held-out poses is model error, not noise.
    """
    robot = _robot(robot_name, tool)
    exact = simulate(_world(robot_name, tool, errors), n_poses=poses, noise=IsotropicNoise(0.0), seed=data_seed, margin_deg=margin_deg, effects=effects, targets_mm=targets_for(tool))
    fit = LevenbergMarquardt().solve(Problem.from_dataset(robot, exact))
    held_out = _held_out(robot_name, tool, errors, effects, held_out_seed, validation_poses, margin_deg)
    return float(position_errors(robot, fit.x, held_out).mean())


def equivalent_sigma_mm(noise, points_base_mm: np.ndarray) -> float:
    """Per-axis isotropic sigma with the same mean variance as the noise model at these points, mm."""
    if isinstance(noise, IsotropicNoise):
        return noise.sigma_mm
    assert isinstance(noise, TrackerNoise)
    radial, transverse = noise.sigmas(TrackerPlacement().to_tracker(points_base_mm))
    return float(np.sqrt(np.mean((radial**2 + 2.0 * transverse**2) / 3.0)))


def _measure_and_identify(run: Run) -> dict:
    robot_name, tool, errors = run.param("robot"), run.param("tool_offset_mm"), run.param("errors")
    robot, world = _robot(robot_name, tool), _world(robot_name, tool, errors)
    effects = effects_of(run)
    noise = noise_model(run.param("noise"))
    ident = simulate(world, n_poses=int(run.param("poses")), noise=noise, seed=run.data_seed, margin_deg=run.margin_deg, effects=effects, targets_mm=targets_for(tool))
    held_out = _held_out(robot_name, tool, errors, effects, derived_seed(run.data_seed, "validation"), run.validation_poses, run.margin_deg)
    model = run.param("model")
    problem = Problem.from_dataset(robot, ident, model=model)  # a compliance model takes the sidecar's payload
    method = run.param("method")
    result = get_method(method).identifier.solve(problem, rng=np.random.default_rng(run.method_seed), method=method, budget=run.budget)
    ident_stats = error_stats(problem.position_errors(result.x))
    if model == DEFAULT_MODEL:
        val = error_stats(position_errors(robot, result.x, held_out))
    else:  # the held-out points are the true ones: the model's own prediction against them
        val = error_stats(problem.for_dataset(held_out).position_errors(result.x))
    # The parameter error needs true DH parameters: a world with placement errors has none (the
    # DH errors it holds are not what a DH fit should converge to), so its cells stay empty; so
    # do the cells of models whose parameters are not the DH errors.
    param = {"rms_position_mm": None, "rms_length_mm": None, "rms_angle_rad": None}
    if world.is_dh_only and model == DEFAULT_MODEL:
        truth = world.dh_errors.reshape(-1)
        param = identifiable_error(result.x, truth, problem.jacobian(np.zeros(problem.n_params)), length_mask(robot.n_joints))
    misfit = _misfit(problem, result, ident)
    return {
        "status": result.status,
        "misfit_sigma_ratio": misfit.sigma_ratio,
        "misfit_p_value": misfit.p_value,
        "fitness_mm": result.fun,
        "rms_mm": ident_stats["rms_mm"],
        "val_mean_mm": val["mean_mm"],
        "val_rms_mm": val["rms_mm"],
        "val_max_mm": val["max_mm"],
        "mismatch_mm": mismatch_mm(run, effects, held_out),
        "noise_sigma_mm": equivalent_sigma_mm(noise, ident.points_mm),
        "param_rms_position_mm": param["rms_position_mm"],
        "param_rms_length_mm": param["rms_length_mm"],
        "param_rms_angle_rad": param["rms_angle_rad"],
        "nfev": result.nfev,
        "nit": result.nit,
        "identify_wall_s": result.wall_s,
    }


def _misfit(problem: Problem, result, ident: Dataset):
    """The misfit test of the run's fit against its noise model (optim/misfit.py); untested for noise-free data."""
    statement, _ = noise_statement(ident)
    fitted = inliers(problem, result)
    if statement is not None and fitted is not problem:
        keep = np.ones(problem.n_poses, bool)
        keep[result.robust["discounted"]] = False
        statement = statement.subset(keep)
    return misfit_test(fitted, result.x, identifiable_basis(fitted), statement, robust=fitted is not problem)


def predicted_floor_mm(run: Run, sigma_mm: float) -> float | None:
    """The held-out mean error a perfect estimator reaches on this run's poses at noise sigma_mm.

    The linearised prediction of optim/uncertainty.py for the run's own robot, tool offset,
    identification poses and held-out poses (noise-free and without joint effects: the floor is
    what the noise alone leaves). Deterministic: the poses come from the run's seeds.
    """
    payload = float(run.param("payload_kg")) if run.compliance_model else 0.0  # what a compliance model assumes
    return _floor(run.param("robot"), run.param("tool_offset_mm"), int(run.param("poses")), run.data_seed, run.validation_poses,
                  run.margin_deg, sigma_mm, run.param("model"), payload)


@lru_cache(maxsize=256)
def _floor(robot_name: str, tool: str, poses: int, data_seed: int, validation_poses: int, margin_deg: float, sigma_mm: float,
           model: str = DEFAULT_MODEL, payload_kg: float = 0.0) -> float | None:
    robot = _robot(robot_name, tool)
    zero = np.zeros((robot.n_joints, 4))
    targets = targets_for(tool)  # several targets: both sets at them, as the run measures
    ident = simulate(robot, zero, poses, noise=IsotropicNoise(0.0), seed=data_seed, margin_deg=margin_deg, targets_mm=targets)
    held_out = simulate(robot, zero, validation_poses, noise=IsotropicNoise(0.0), seed=derived_seed(data_seed, "validation"), margin_deg=margin_deg, targets_mm=targets)
    problem = Problem.from_dataset(robot, ident, model=model, **({} if model == DEFAULT_MODEL else {"payload_kg": payload_kg}))
    x = np.zeros(problem.n_params)
    val = problem.for_dataset(held_out)
    return parameter_uncertainty(problem, x, sigma_mm=sigma_mm).predict(val.jacobian(x).reshape(val.n_poses, 3, -1))["mean_mm"]  # each row at its target


def run_one(run: Run) -> RunRow:
    """The results row of one run.

    An exception inside the run (a pose request the arm cannot meet, a solver failure) becomes
    a row with status FAILED and the message: it is as reproducible as a result, and one bad
    cell must not stop a study of thousands of runs.
    """
    start = time.perf_counter()
    row = {"run_id": run.run_id, **dict(run.params), "repeat": run.repeat, "data_seed": run.data_seed, "method_seed": run.method_seed}
    try:
        with limited_kernel_threads(1), single_blas_thread():  # a study runs one worker per core: no second thread (models/threads.py)
            row.update(_measure_and_identify(run))
    except Exception as exc:  # noqa: BLE001 - recorded in the row, see the docstring
        row["status"] = StopReason.FAILED
        row["error"] = " ".join(f"{type(exc).__name__}: {exc}".split())[:ERROR_TEXT_LIMIT]
    return RunRow(**row, wall_s=time.perf_counter() - start)
