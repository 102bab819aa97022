"""``calsim calibrate`` as a library call: a measured dataset, the model chosen and built, the held-out set checked.

    from calsim.models import load_robot, read_dataset
    from calsim.optim.studies.calibrate_spec import CalibrateSpec, prepare_calibrate
    arm = load_robot("kr10-paper")
    spec = CalibrateSpec(arm, read_dataset(path, robot=arm), path, validation=held_out_path, method="lm")
    case = prepare_calibrate(spec)
    case.calibrate().record.validation.truth.mean_mm      # mm (a simulated file); .to_json() is result.json

The command line reads the identification file and finds its robot (the sidecar's, --robot,
--tool-offset: cli/options.py), then builds the ``CalibrateSpec``; ``prepare_calibrate`` chooses
and builds the identification model, reads and checks the held-out file, and sets the search box;
the command then identifies with the progress bar and the recording, writes and prints
(cli/calibrate_cmd.py). The steps keep the command's order, so its checks fail in the same order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.campaign_arm import check_same_campaign_arm
from calsim.models.columns import Columns, column_warnings
from calsim.models.dataset import Dataset, read_dataset
from calsim.models.robot import Robot
from calsim.optim.budget import DEFAULT_BUDGET
from calsim.optim.calibration import Calibration, calibrate
from calsim.optim.idmodels import DEFAULT_MODEL, SEVERAL_TARGETS, ModelBase
from calsim.optim.defaults import CALIBRATE_METHOD
from calsim.optim.studies.run import choose_model, compliance_options, robot_entries


@dataclass(frozen=True, eq=False)
class CalibrateSpec:
    """What ``calsim calibrate`` identifies from and how (every option parsed).

    ``robot``: the nominal robot of the data (tool offset included); ``dataset``: the
    identification set, read; ``data``: its file (named in result.json, the title, messages).
    ``validation``: the held-out CSV, read by ``prepare_calibrate`` with ``columns`` against
    ``robot``; ``validation_targets_mm``: (K, 3) offsets in DH frame J, mm, its point groups are
    read at (--targets), None: its sidecar's. ``method``: a registered name, already resolved (lm
    -> lm-robust); ``budget``: fitness evaluations (None: the configured iterations).
    ``model``: a registered model name or "auto" (``folds``-fold cross-validation); ``ridge``:
    None, a lambda >= 0 or "auto". ``estimate``: frame blocks, a subset of ("base", "tool");
    ``fix`` / ``free``: parameter-name patterns; ``bound_mm`` / ``bound_rad``: the search box's
    half widths on length (mm) / angle (rad) errors, None: the model's. ``noise_mm``: the stated
    sigma per axis, mm, for the misfit test, None: the data's. ``payload_kg`` / ``mass_scale`` /
    ``compliance_joints`` (1-based): the +compliance options.
    """

    robot: Robot
    dataset: Dataset
    data: Path
    validation: Path | None = None
    columns: Columns | None = None
    validation_targets_mm: np.ndarray | None = None
    method: str = CALIBRATE_METHOD  # calsim calibrate's default (optim/defaults.py), as the command's
    seed: int = 0
    budget: int | None = DEFAULT_BUDGET
    model: str = DEFAULT_MODEL
    ridge: float | str | None = None
    folds: int = 5
    estimate: tuple[str, ...] = ()
    fix: str | tuple[str, ...] | None = None
    free: str | tuple[str, ...] | None = None
    bound_mm: float | None = None
    bound_rad: float | None = None
    noise_mm: float | None = None
    payload_kg: float | None = None
    mass_scale: float = 1.0
    compliance_joints: tuple[int, ...] | None = None

    @property
    def model_options(self) -> dict:
        """The build options of the +compliance models (kg, factor, 1-based joints)."""
        return compliance_options(self.payload_kg, self.mass_scale, self.compliance_joints)


@dataclass(frozen=True, eq=False)
class CalibrateCase:
    """A calibration before it identifies (``prepare_calibrate``): the data, the built model, the box.

    ``entries``: what result.json records beside the calibration (dataset, robot, model
    selection); ``title``: the summary's and the recording's; ``notes``: warnings of the reading
    (ignored columns); ``bounds``: (lower, upper) search box of the model's parameters.
    """

    spec: CalibrateSpec
    identification: Dataset
    validation: Dataset | None
    model: ModelBase
    ridge: float
    entries: dict
    title: str
    notes: list[str]
    bounds: tuple

    def calibrate_options(self) -> dict:
        """Keyword arguments of ``optim.calibrate`` (after robot and dataset) for this case."""
        s = self.spec
        return dict(method=s.method, seed=s.seed, validation=self.validation, extra=self.entries, estimate=s.estimate, bounds=self.bounds,
                    model=self.model, budget=s.budget, fix=s.fix, free=s.free, noise_mm=s.noise_mm, ridge=self.ridge)

    def calibrate(self, callback: Callable[[int, float], None] | None = None) -> Calibration:
        """Identify and validate (optim/calibration.py); ``callback(iteration, best_mm)``: progress."""
        return calibrate(self.spec.robot, self.identification, callback=callback, **self.calibrate_options())


def prepare_calibrate(spec: CalibrateSpec, *, on_selection=None, on_model=None) -> CalibrateCase:
    """Choose and build the model, read and check the held-out set, set the search box.

    In the command's order: the model selection (--model auto, --ridge auto), ``on_model(name)``
    with the chosen model's name (the command line refuses exports it cannot express), the build,
    the held-out file, the bounds. Raises InputError where the command does.
    ``on_selection(selection)``: called when a selection ran.
    """
    from calsim.optim.idmodels import get_model

    arm, dataset = spec.robot, spec.dataset
    auto = str(spec.model).strip().lower() == "auto"
    named = None if auto else get_model(spec.model)
    chosen_model, ridge, chosen = choose_model(
        arm, dataset, named, auto, spec.ridge, spec.folds, seed=spec.seed, noise_mm=spec.noise_mm, estimate=spec.estimate,
        model_options=spec.model_options, fix=spec.fix, free=spec.free, on_selection=on_selection,
    )
    if on_model is not None:
        on_model(chosen_model.name)
    built = chosen_model.build(arm, meta=dataset.meta, **spec.model_options)
    held_out = _read_held_out(spec, chosen_model.name)
    title = f"calsim calibrate {spec.data.name} --method {spec.method}" + (f" --model {chosen_model.name}" if chosen_model.name != DEFAULT_MODEL else "")
    notes = column_warnings((spec.data, dataset), (spec.validation, held_out))
    bounds = model_bounds(built, spec.bound_mm, spec.bound_rad)
    entries = {"dataset": str(spec.data), **robot_entries(arm), **chosen}
    return CalibrateCase(spec, dataset, held_out, built, ridge, entries, title, notes, bounds)


def _read_held_out(spec: CalibrateSpec, model: str) -> Dataset | None:
    """The held-out file read like the identification's, refused if it measures another arm, at its targets."""
    if spec.validation is None:
        return None
    held_out = read_dataset(spec.validation, robot=spec.robot, columns=spec.columns, targets_mm=spec.validation_targets_mm)
    check_same_campaign_arm(spec.robot, spec.dataset, spec.data, held_out, spec.validation)
    return held_out_at_its_targets(spec.robot, spec.dataset, held_out, spec.validation, spec.estimate, model)


def model_bounds(model: ModelBase, bound_mm: float | None, bound_rad: float | None):
    """The model's search box, its lengths / angles set to +-bound_mm (mm) / +-bound_rad (rad) where given."""
    for value, flag in ((bound_mm, "--bound-mm"), (bound_rad, "--bound-rad")):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InputError(f"{flag} must be finite and positive, got {value}")
    return model.default_bounds(bound_mm, bound_rad)


def held_out_at_its_targets(arm: Robot, identification, held_out, source, estimate: tuple[str, ...] = (), model: str = "dh"):
    """The held-out set, scored at the targets it was measured at.

    A several-target set carries its rows' targets already; a one-target set whose sidecar names
    another ``tool_offset_mm`` (DH frame J) than ``arm``'s gets that offset as every row's target
    (``tool_offsets_mm`` of one entry, in memory only). Per-row targets work with the ``dh``
    identification model only (``model``); another model's is an InputError. With ``estimate``
    holding "tool" the identified correction belongs to the identification's targets: a held-out
    target not among them is an InputError.
    """
    tool = held_out.meta.get("tool_offset_mm")
    if held_out.n_targets == 1 and "tool_offsets_mm" not in held_out.meta and tool is not None and not np.array_equal(np.asarray(tool, float), arm.tool):
        held_out = replace(held_out, meta={**held_out.meta, "tool_offsets_mm": [list(map(float, tool))]})
    if held_out.targets_mm is not None and model not in SEVERAL_TARGETS:
        raise InputError(f"{source}: measures other targets than the robot's tool offset; model {model!r} takes the identification's one target, the dh model several")
    if "tool" in estimate:
        known = arm.tool[None] if identification.targets_mm is None else np.unique(identification.targets_mm, axis=0)
        seen = arm.tool[None] if held_out.targets_mm is None else np.unique(held_out.targets_mm, axis=0)
        foreign = [t for t in seen if not np.any(np.all(np.abs(known - t) <= 1e-9, axis=1))]
        if foreign:
            raise InputError(
                f"{source}: measures target {', '.join(f'{v:g}' for v in foreign[0])} mm, which the identification data do not; "
                "the tool correction of --estimate tool holds for the identification's targets only: validate at those or drop --estimate tool"
            )
    return held_out
