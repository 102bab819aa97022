"""One calibration end to end, as a library call: simulate a campaign, choose the model, identify, validate.

    from calsim.models import load_robot, make_world
    from calsim.optim.studies.run import RunSpec, run
    outcome = run(RunSpec(make_world("table2", load_robot("kr10-paper"), seed=0), noise=IsotropicNoise(0.01), method="lm"))
    outcome.record.validation.truth.mean_mm          # mm; outcome.record.to_json() is result.json

``calsim run`` is this call plus its option parsing, the run folder (files written all or
nothing), the progress bar, the recording and the console summary (cli/calibrate_cmd.py):
``RunSpec`` (what to simulate and how to identify) -> ``prepare_run`` -> ``RunCase`` (the two
simulated datasets, the chosen and built model, checked) -> ``RunCase.calibrate`` ->
``RunOutcome`` (the case and its ``Calibration``). docs/design.md, "Data flow", draws it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from calsim.models.dataset import Dataset
from calsim.models.robot import Robot
from calsim.models.world import World
from calsim.optim.budget import DEFAULT_BUDGET
from calsim.optim.calibration import Calibration, calibrate
from calsim.optim.idmodels import DEFAULT_MODEL, ModelBase
from calsim.optim.records import CalibrationRecord
from calsim.optim.registry import DEFAULT_METHOD
from calsim.sim.joint_effects import JointEffects
from calsim.sim.noise import NoiseModel
from calsim.sim.outliers import GrossErrors


@dataclass(frozen=True, eq=False)
class RunSpec:
    """What ``calsim run`` simulates and how it identifies (every option parsed, none read from files).

    ``world``: the actual arm (its ``robot`` the nominal one, tool included; models/world.py);
    ``errors``: the error set's name, recorded in the sidecars. ``noise``: a sim.noise model;
    ``outliers``: gross errors on the identification poses (sim/outliers.py), or None;
    ``targets_mm``: (K, 3) target offsets in DH frame J, mm, for several targets per pose;
    ``effects``: joint effects of the simulated arm (sim/joint_effects.py), or None. The
    identification set uses ``seed``, the held-out set ``seed + 1``. ``method``: a registered
    name (already resolved, e.g. lm -> lm-robust); ``budget``: fitness evaluations (None: the
    configured iterations). ``model``: a registered model name or "auto" (cross-validation with
    ``folds`` folds); ``ridge``: None, a lambda >= 0 or "auto" (optim/model_selection.py);
    ``payload_kg`` / ``mass_scale`` / ``compliance_joints``: the +compliance options;
    ``fix`` / ``free``: parameter-name patterns (optim/selection.py).
    """

    world: World
    noise: NoiseModel
    errors: str = "table2"
    poses: int = 20
    validation_poses: int = 200
    seed: int = 0
    method: str = DEFAULT_METHOD
    budget: int | None = DEFAULT_BUDGET
    model: str = DEFAULT_MODEL
    payload_kg: float | None = None
    mass_scale: float = 1.0
    compliance_joints: tuple[int, ...] | None = None
    fix: str | tuple[str, ...] | None = None
    free: str | tuple[str, ...] | None = None
    ridge: float | str | None = None
    folds: int = 5
    outliers: GrossErrors | None = None
    targets_mm: np.ndarray | None = None
    effects: JointEffects | None = None

    @property
    def robot(self) -> Robot:
        """The nominal robot the identification sees (tool included)."""
        return self.world.robot

    @property
    def model_options(self) -> dict:
        return compliance_options(self.payload_kg, self.mass_scale, self.compliance_joints)


@dataclass(frozen=True, eq=False)
class RunCase:
    """A run before it identifies: the simulated datasets and the checked model (``prepare_run``).

    ``entries``: what result.json records beside the calibration (robot, noise, model selection).
    """

    spec: RunSpec
    identification: Dataset
    validation: Dataset
    model: ModelBase  # the identification model, built for the robot and the data
    ridge: float  # lambda of the ridge towards nominal; 0: plain least squares
    entries: dict

    def calibrate_options(self) -> dict:
        """Keyword arguments of ``optim.calibrate`` (after robot and dataset) for this case."""
        s = self.spec
        return dict(method=s.method, seed=s.seed, validation=self.validation, extra=self.entries, budget=s.budget,
                    bounds=self.model.default_bounds(None, None), model=self.model, fix=s.fix, free=s.free, ridge=self.ridge)

    def calibrate(self, callback: Callable[[int, float], None] | None = None) -> Calibration:
        """Identify and validate (optim/calibration.py); ``callback(iteration, best_mm)``: progress."""
        return calibrate(self.spec.robot, self.identification, callback=callback, **self.calibrate_options())


@dataclass(frozen=True, eq=False)
class RunOutcome:
    """What a run produced: its case (the simulated datasets) and the calibration."""

    case: RunCase
    calibration: Calibration

    @property
    def record(self) -> CalibrationRecord:
        """The calibration's record (result.json; ``calsim run`` adds ``calibrated_arm`` when it writes)."""
        return self.calibration.record


def compliance_options(payload_kg: float | None, mass_scale: float, compliance_joints: tuple[int, ...] | None) -> dict:
    """The build options of the +compliance models (kg, factor, 1-based joints), as ModelBase.build takes them."""
    return {"payload_kg": payload_kg, "mass_scale": mass_scale, "compliance_joints": None if compliance_joints is None else list(compliance_joints)}


def robot_entries(arm: Robot) -> dict:
    """What result.json records of the nominal robot, so the calibrated arm can be rebuilt from it."""
    return {"robot": arm.source or arm.name, "robot_name": arm.name, "tool_offset_mm": list(arm.tool_offset_mm)}


def choose_model(arm, dataset, spec, auto, ridge_choice, folds, *, seed, noise_mm, estimate, model_options, fix=None, free=None, on_selection=None):
    """(model spec, ridge lambda, result.json entries): --model auto's winner or the named model, and the ridge to fit with.

    ``spec``: the named model's spec (optim/idmodels), None with ``auto``; ``ridge_choice``: None,
    a lambda or "auto". ``on_selection(selection)``: called with a model selection when one ran
    (the command line prints its lines)."""
    if not auto and ridge_choice != "auto":
        return spec, float(ridge_choice or 0.0), ({"ridge": ridge_choice} if ridge_choice else {})
    from calsim.optim.idmodels import get_model
    from calsim.optim.misfit import noise_statement
    from calsim.optim.model_selection import select

    statement, _ = noise_statement(dataset, noise_mm)
    selection = select(arm, dataset, models=None if auto else [spec.name], folds=folds, ridge=ridge_choice,
                       seed=seed, noise=statement, model_options=model_options, estimate=estimate, fix=fix, free=free)
    if on_selection is not None:
        on_selection(selection)
    return get_model(selection.winner), float(selection.ridge), {"model_selection": selection.to_dict(), "ridge": selection.ridge}


def prepare_run(spec: RunSpec, *, on_selection=None, on_model=None) -> RunCase:
    """Simulate the run's two datasets, choose and build the model, check everything before any work.

    Raises InputError for a case no identifier can use (optim/report.py checks) or a budget too
    small for the method. ``on_selection(selection)``: called when --model auto / --ridge auto
    ran a selection; ``on_model(name)``: called with the chosen model's name before it is built
    (the command line refuses exports the model cannot express there).
    """
    from calsim.optim.idmodels import get_model
    from calsim.optim.problem import Problem
    from calsim.optim.registry import check_method_budget
    from calsim.optim.report import check_dataset
    from calsim.sim.campaign import simulate

    auto = str(spec.model).strip().lower() == "auto"
    named = None if auto else get_model(spec.model)
    world, meta = spec.world, {"error_set": spec.errors}
    shared = dict(noise=spec.noise, extra_meta=meta, targets_mm=spec.targets_mm, effects=spec.effects)
    ident = simulate(world, None, spec.poses, seed=spec.seed, outliers=spec.outliers, **shared)
    held_out = simulate(world, None, spec.validation_poses, seed=spec.seed + 1, **shared)  # the held-out set stays clean
    model_spec, ridge, chosen = choose_model(
        spec.robot, ident, named, auto, spec.ridge, spec.folds, seed=spec.seed, noise_mm=None, estimate=(),
        model_options=spec.model_options, fix=spec.fix, free=spec.free, on_selection=on_selection,
    )
    if on_model is not None:
        on_model(model_spec.name)
    built = model_spec.build(spec.robot, meta=ident.meta, **spec.model_options)
    problem = Problem.from_dataset(spec.robot, ident, model=built, fix=spec.fix, free=spec.free)
    check_dataset(problem, ident)  # reject before anything is written
    check_method_budget(spec.method, spec.budget, problem.n_free)
    entries = {**robot_entries(spec.robot), "noise": spec.noise.describe(), **chosen}
    return RunCase(spec, ident, held_out, built, ridge, entries)


def run(spec: RunSpec, callback: Callable[[int, float], None] | None = None) -> RunOutcome:
    """``calsim run`` without files or printing: the same datasets, model and result, bit for bit."""
    case = prepare_run(spec)
    return RunOutcome(case, case.calibrate(callback))


def least_squares_comparison(case: RunCase, calibration: Calibration) -> str | None:
    """The run's closing line when its method does not end at a least-squares optimum (the paper's
    swarms): its held-out error beside the least-squares minimum's on the same data and the noise
    floor, mm; None otherwise.

    The least-squares minimum is the Gauss-Newton polish the uncertainty is evaluated at
    (optim/covariance_point.py: the optimum LM reaches, without loading scipy.optimize).
    Held-out figures are the mean error against the true positions when the run has them, else
    the measured ones. The floor is what the stated noise leaves a least-squares fit: the
    predicted held-out mean error against the truth at the stated sigma.
    """
    from calsim.optim.report import held_out_validation

    polish = calibration.record.uncertainty.get("evaluated_at")
    ours = calibration.validation
    if polish is None or ours is None:
        return None
    theirs = held_out_validation(calibration.problem, calibration.uncertainty.x, case.validation, calibration.uncertainty)
    figure = lambda v: v.truth.mean_mm if v.truth is not None else v.mean_mm  # noqa: E731
    a, b = figure(ours), figure(theirs)
    if a is None or b is None:
        return None
    against = "against the true positions" if ours.truth is not None else "measured"
    line = f"{calibration.result.method} held-out {a:.3g} mm; least squares (LM's minimum) on the same data {b:.3g} mm"
    predicted = ours.predicted_at_stated_sigma or ours.predicted
    if predicted is not None and predicted.truth is not None and predicted.truth.mean_mm is not None:
        line += f", noise floor {predicted.truth.mean_mm:.3g} mm"
    return line + f" (held-out mean error, {against}" + (f"; {a / b:.3g}x the least-squares one)" if b > 0 else ")")
