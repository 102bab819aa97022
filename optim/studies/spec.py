"""A study: the grid of runs (axes × repeats), read from options or a TOML file, checked up front.

Every axis value has one canonical form, a string or a number, used in ``study.json``, in the
results CSV and in the hashes that name and seed each run:

    robot             preset name or robot file path          "kr10-paper"
    tool_offset_mm    "robot" (the robot file's) or "x,y,z"   "30.0,20.0,100.0"
                      or several targets "x,y,z;x,y,z;..."   "0.0,0.0,50.0;100.0,0.0,50.0;..."
    errors            table2 | zero | random:SEED:LEN_MM:ANG_RAD | realistic:SEED   "random:1:0.25:0.001"
    noise             isotropic sigma in mm, or "tracker"    0.01
    poses             identification pose count              20
    method            a name from optim.registry.METHODS     "lm"
    compliance        off | a preset (kr10) | a custom table's name
    payload_kg        payload on the flange (used when compliance is on)
    encoder_step_deg  encoder resolution of the recorded angles, 0: exact
    backlash_deg      transmission dead band, 0: none

Seeds are derived from the parameters, never from the order of execution (see ``seeds``): the
data of a run (poses, noise draws, held-out poses) depend on the robot, tool, error set, repeat
and study seed only, so cells that differ in noise, pose count, method or joint effects are
paired (common random numbers); the identifier's seed depends on every parameter.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from calsim.files.documents import read_toml_file
from calsim.models.error_sets import ERROR_SETS, make_error_table, make_world
from calsim.files.exceptions import InputError
from calsim.files.limits import MAX_POSES, MAX_RUNS, POSES_WHY, check_seed
from calsim.models.robot import Robot, load_robot
from calsim.models.world import World
from calsim.optim.budget import check_budget_limit
from calsim.optim.defaults import DEFAULT_MODEL
from calsim.optim.identifiability import analyse_model, analyse_robot, structural_configurations
from calsim.optim.idmodels import get_model
from calsim.sim.compliance import Compliance
from calsim.sim.noise import NoiseModel
from calsim.sim.noise import noise_model as sim_noise_model
from calsim.sim.tracker import check_margin

from .axes import (  # canonical_tool is part of this module's interface too (tests)
    _non_negative, canonical_tool, canonical_errors, canonical_noise, canonical_poses, canonical_method, canonical_model, canonical_compliance,
)
from .definition import AXES, AXIS_COLUMNS, AXIS_DEFAULTS, AXIS_KEYS, FORMAT, LATER_AXES, SETTINGS, Study  # noqa: F401  (this module's interface too)


@dataclass(frozen=True)
class Run:
    """One run of a study: a pure function of these fields (``runner.run_one``)."""

    params: tuple[tuple[str, object], ...]  # (column, canonical value) for every axis
    repeat: int
    run_id: str  # hash of params + repeat: names the run in results.csv
    data_seed: int  # poses, noise and held-out poses
    method_seed: int  # the identifier's rng
    validation_poses: int
    margin_deg: float
    compliance_model: Compliance | None  # the cell's compliance (its payload is the payload_kg axis), or None for "off"
    budget: int | None = None  # fitness evaluations of a global method; None: its configured iterations

    def param(self, column: str):
        return dict(self.params)[column]


def _hash_int(*parts) -> int:
    """63-bit integer from the canonical JSON of ``parts`` (a seed or an id, stable across runs)."""
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True, separators=(",", ":")).encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def derived_seed(seed: int, label: str) -> int:
    """An independent seed for a named sub-stream of a run (e.g. its held-out poses)."""
    return _hash_int(label, seed)


def seeds(params: dict, repeat: int, study_seed: int) -> tuple[int, int]:
    """(data seed, method seed) of a run."""
    scenario = [params["robot"], params["tool_offset_mm"], params["errors"]]
    data = _hash_int("data", study_seed, scenario, repeat)
    method = _hash_int("method", study_seed, _hashed(params), repeat)
    return data, method


def run_id(params: dict, repeat: int) -> str:
    return f"{_hash_int('run', _hashed(params), repeat):016x}"


def _hashed(params: dict) -> list:
    """The (column, value) pairs a run's id and method seed hash: later axes only off their default."""
    later = {column: default for column, default in LATER_AXES.values()}
    return [[c, params[c]] for c in AXIS_COLUMNS if not (c in later and params[c] == later[c])]


# ---- the study ------------------------------------------------------------------------------


def _known_robot(value) -> str:
    load_robot(str(value))  # unknown robot: fail now
    return str(value)


def _canonical_axis(key: str, values, custom: dict) -> list:
    if not isinstance(values, list):
        values = [values]
    if not values:
        raise InputError(f"study axis '{key}' is empty")
    canonical = {
        "robots": lambda v: [_known_robot(v)],
        "tool_offsets_mm": lambda v: [canonical_tool(v)],
        "errors": canonical_errors,  # one entry may expand to several error sets
        "noise": lambda v: [canonical_noise(v)],
        "poses": lambda v: [canonical_poses(v)],
        "methods": lambda v: [canonical_method(v)],
        "models": lambda v: [canonical_model(v)],
        "compliance": lambda v: [canonical_compliance(v, custom)],
    }.get(key, lambda v: [_non_negative(v, key)])
    out = [c for v in values for c in canonical(v)]
    repeated = sorted({str(v) for v in out if out.count(v) > 1})
    if repeated:
        raise InputError(f"study axis '{key}' lists {', '.join(repeated)} more than once")
    return out


def build_study(grid: dict, settings: dict, source: str = "options") -> Study:
    """The canonical study (``Study.to_json()`` is study.json) from raw axis values and settings.

    Raises InputError, before any run, on an unknown key, method, robot or error set, an empty
    axis, a negative noise, mass, step or count, or a pose count too small to identify anything.
    """
    unknown = set(grid) - set(AXIS_KEYS)
    if unknown:
        raise InputError(f"{source}: unknown study axis {', '.join(sorted(unknown))}; axes are {', '.join(AXIS_KEYS)}")
    unknown = set(settings) - set(SETTINGS)
    if unknown:
        raise InputError(f"{source}: unknown setting {', '.join(sorted(unknown))}; settings are {', '.join(SETTINGS)}")
    custom: dict = {}
    axes = {key: _canonical_axis(key, grid.get(key, default), custom) for key, _, default in AXES}
    merged = {**SETTINGS, **settings}
    for key in ("seed", "repeats", "validation_poses"):
        value = merged[key]
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{source}: '{key}' must be an integer, got {value!r}")
    if merged["repeats"] < 1 or merged["validation_poses"] < 1:
        raise InputError(f"{source}: 'repeats' and 'validation_poses' must be at least 1")
    check_seed(merged["seed"], f"{source}: 'seed'")
    if merged["validation_poses"] > MAX_POSES:
        raise InputError(f"{source}: 'validation_poses' must be at most {MAX_POSES}, got {merged['validation_poses']} ({POSES_WHY})")
    total = merged["repeats"] * math.prod(len(values) for values in axes.values())
    if total > MAX_RUNS:
        raise InputError(
            f"{source}: the study has {total} runs (repeats x the product of the axis lengths), more than {MAX_RUNS}; "
            "every run is kept in memory and in results.csv: split it into several studies"
        )
    merged["margin_deg"] = _non_negative(merged["margin_deg"], "margin_deg")
    merged["budget"] = _budget_setting(merged["budget"], source)
    study = Study(
        axes=tuple((key, tuple(values)) for key, values in axes.items()), seed=merged["seed"], repeats=merged["repeats"],
        validation_poses=merged["validation_poses"], margin_deg=merged["margin_deg"], budget=merged["budget"],
        compliance_models=tuple(custom.values()),
    )
    _check_combinations(study)
    return study


def check_definition(doc, source) -> Study:
    """The study of a stored definition (study.json), checked as the command line checks one; InputError if it is not.

    It must be exactly what ``build_study`` makes of its own settings and grid (a hand edit that
    changes a type, drops a key or steps outside a limit is refused), so a resumed study and
    ``--summary`` never trust more than a new study would. Returns ``Study.from_json(doc)``.
    """
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{source}: not a study definition of this calsim version")
    grid, custom = doc.get("grid"), doc.get("compliance_models", {})
    if not isinstance(grid, dict) or not isinstance(custom, dict) or not all(isinstance(m, dict) for m in custom.values()):
        raise InputError(f"{source}: 'grid' and 'compliance_models' must be JSON objects")
    settings = {k: v for k, v in doc.items() if k not in ("format", "grid", "compliance_models")}
    tables = {name: {k: v for k, v in model.items() if k != "payload_kg"} for name, model in custom.items()}
    raw = dict(grid)
    if isinstance(raw.get("compliance"), list):  # custom models are stored by name, defined in compliance_models
        raw["compliance"] = [tables.get(v, v) if isinstance(v, str) else v for v in raw["compliance"]]
    try:
        rebuilt = build_study(raw, settings, source=str(source))
    except InputError as exc:
        text = str(exc)
        raise InputError(text if text.startswith(str(source)) else f"{source}: {text}") from None
    except (TypeError, ValueError, KeyError, AttributeError, OverflowError) as exc:
        raise InputError(f"{source}: not a valid study definition ({type(exc).__name__}: {exc})") from None
    if "budget" not in doc:  # written before budgets existed: resumed with the configured iterations
        rebuilt = replace(rebuilt, budget=None, budget_written=False)
    written = rebuilt.to_json()
    if written != doc:
        changed = sorted(k for k in set(written) | set(doc) if written.get(k) != doc.get(k))
        raise InputError(f"{source}: is not what calsim writes for its own settings (it differs in {', '.join(changed)}); was it edited by hand?")
    return Study.from_json(doc)  # the document's own values (equal to the rebuilt ones)


def _budget_setting(value, source: str) -> int | None:
    """A positive whole number of evaluations, or "paper" / None for the configured iterations."""
    if value is None or (isinstance(value, str) and value.strip().lower() == "paper"):
        return None
    try:
        budget = int(value) if not isinstance(value, (bool, float)) else None
    except ValueError:
        budget = None
    if budget is None or budget < 1:
        raise InputError(f"{source}: 'budget' must be a positive number of fitness evaluations or 'paper', got {value!r}")
    check_budget_limit(budget, f"{source}: 'budget'")
    return budget


def _check_combinations(study: Study) -> None:
    """Checks that need two axes at once: joint counts, and enough poses for the identifiable rank."""
    models = {name: study.compliance_model(name) for name in study.values("compliance")}
    for robot_name, tool in itertools.product(study.values("robots"), study.values("tool_offsets_mm")):
        robot = robot_for(robot_name, tool)
        for errors in study.values("errors"):
            world_of(errors, robot)
        for name, model in models.items():
            if model is not None and model.n_joints != robot.n_joints:
                raise InputError(f"compliance {name!r} describes {model.n_joints} joints, robot {robot.name} has {robot.n_joints}")
        check_margin(robot, math.radians(study.margin_deg))
        q = structural_configurations(robot)
        for model_name in study.values("models"):
            if model_name == DEFAULT_MODEL:
                rank = analyse_robot(robot, q).rank
            else:  # builds the model: a Hayati model on an arm without parallel axes, masses missing, ...
                rank = analyse_model(get_model(model_name).build(robot), q).rank
            too_few = [n for n in study.values("poses") if 3 * n <= rank]
            if too_few:
                raise InputError(
                    f"pose count {too_few[0]} gives {3 * too_few[0]} equations for the {rank} parameters robot {robot.name} "
                    f"can identify with model {model_name}; use at least {rank // 3 + 1} poses"
                )


def robot_for(robot_name: str, tool: str) -> Robot:
    """The robot with the tool offset of a canonical tool value (several targets: the robot file's)."""
    robot = load_robot(robot_name)
    return robot if tool == "robot" or ";" in tool else robot.with_tool([float(v) for v in tool.split(",")])


def targets_for(tool: str) -> np.ndarray | None:
    """(K, 3) offsets (mm, DH frame J) of a several-target tool value, else None."""
    return np.array([[float(v) for v in t.split(",")] for t in tool.split(";")]) if ";" in tool else None


def error_table(errors: str, robot: Robot) -> np.ndarray:
    """(J, 4) error table of a canonical DH-only error-set value (table2, zero, random:...).

    A study's random set draws from default_rng(SEED), not from the CLI's error_set_rng(SEED):
    older study folders hold rows of exactly these tables.
    """
    name, *rest = errors.split(":")
    if name != "random":
        return make_error_table(name, robot.n_joints)
    rng = np.random.default_rng(int(rest[0]))
    return make_error_table("random", robot.n_joints, rng=rng, length_mm=float(rest[1]), angle_rad=float(rest[2]))


def world_of(errors: str, robot: Robot) -> World:
    """The actual arm of a canonical error-set value; a DH-only set is its error table on ``robot``.

    ``realistic:SEED`` is ``make_world("realistic", robot, seed=SEED)``, the world of
    ``calsim simulate --errors realistic --seed SEED``.
    """
    name, *rest = errors.split(":")
    if not ERROR_SETS[name].dh_only:
        return make_world(name, robot, seed=int(rest[0]))
    return World.from_error_table(robot, error_table(errors, robot))


def noise_model(noise) -> NoiseModel:
    """The noise model of a canonical axis value: a sigma in mm, or "tracker"."""
    return sim_noise_model("tracker") if noise == "tracker" else sim_noise_model("isotropic", float(noise))


def load_study_file(path: Path) -> Study:
    """Study definition from a TOML file: top-level settings and a [grid] table of axes."""
    path = Path(path)
    doc = read_toml_file(path, f"no such study file: {path}", "study file")
    grid = doc.pop("grid", {})
    if not isinstance(grid, dict):
        raise InputError(f"{path}: [grid] must be a table of axes")
    return build_study(grid, doc, source=str(path))


def expand(study: Study) -> list[Run]:
    """Every run of the study, repeat outermost (so a partial study covers every cell early).

    A payload only loads a compliant arm: with compliance off the payload axis collapses to one
    cell, recorded as payload_kg = 0, instead of repeating the same experiment per payload.
    """
    runs = []
    seen = set()
    for repeat in range(study.repeats):
        for values in itertools.product(*(study.values(key) for key in AXIS_KEYS)):
            params = dict(zip(AXIS_COLUMNS, values))
            if params["compliance"] == "off":
                params["payload_kg"] = 0.0
            key = (repeat, tuple(params.values()))
            if key in seen:
                continue
            seen.add(key)
            data_seed, method_seed = seeds(params, repeat, study.seed)
            runs.append(
                Run(
                    params=tuple(params.items()),
                    repeat=repeat,
                    run_id=run_id(params, repeat),
                    data_seed=data_seed,
                    method_seed=method_seed,
                    validation_poses=study.validation_poses,
                    margin_deg=study.margin_deg,
                    compliance_model=study.compliance_model(params["compliance"]),
                    budget=study.budget,  # None for a study.json from before budgets too: run as it was
                )
            )
    return runs
