"""What a calibration produces, as frozen records; result.json is their serialisation (docs/design.md).

``CalibrationRecord`` is the result.json content with typed fields; ``Validation`` its held-out
block (``Prediction`` what the uncertainty predicts there, ``ErrorFigures`` mean / rms / max mm).
Each has one ``to_json()`` (a JSON-ready dict, keys in the file's order) and one ``from_json()``
(reads files written before the ``schema_version`` field too: their layout is version 1's).
Numbers are stored JSON-ready: Python floats, non-finite ones as None, lists as tuples.

Sub-reports that belong to other modules stay their ``to_dict()`` mappings here:
``identifiability`` (optim/identifiability.py), ``uncertainty`` (optim/uncertainty.py),
``misfit`` (optim/misfit.py), ``model_description`` (optim/idmodels), ``frames``
(optim/frames.py), ``robust`` (optim/robust.py), ``calibrated_arm`` (models/calibrated.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

SCHEMA_VERSION = 1  # result.json / compare.json layout; files without the field are version 1 too


def json_safe(value):
    """``value`` with numpy scalars / arrays as Python numbers / lists, tuples as lists, non-finite floats as None."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    return value


def _number(value) -> float | None:
    return None if value is None else json_safe(float(value))


def _tuple(value) -> tuple | None:
    """A JSON list (of lists) as a tuple (of tuples); None stays None."""
    if value is None:
        return None
    return tuple(_tuple(v) if isinstance(v, (list, tuple)) else v for v in value)


def check_schema(doc: dict, what: str) -> None:
    """A document of a newer layout than this calsim reads is refused (ValueError; callers make it one line)."""
    version = doc.get("schema_version", 1)
    if not isinstance(version, int) or version > SCHEMA_VERSION:
        raise ValueError(f"{what} has schema_version {version!r}; this calsim reads up to {SCHEMA_VERSION}")


@dataclass(frozen=True)
class ErrorFigures:
    """Mean / RMS / max position error, mm (None where undefined)."""

    mean_mm: float | None
    rms_mm: float | None
    max_mm: float | None

    def to_json(self) -> dict:
        return {"mean_mm": self.mean_mm, "rms_mm": self.rms_mm, "max_mm": self.max_mm}

    @classmethod
    def from_json(cls, doc: dict) -> ErrorFigures:
        return cls(_number(doc["mean_mm"]), _number(doc["rms_mm"]), _number(doc["max_mm"]))


@dataclass(frozen=True)
class PredictedFigures(ErrorFigures):
    """Predicted held-out errors, mm, with the 5-95 % range of the mean over the parameter covariance."""

    mean_mm_5_95: tuple[float, float] | None = None

    def to_json(self) -> dict:
        return {**super().to_json(), "mean_mm_5_95": None if self.mean_mm_5_95 is None else list(self.mean_mm_5_95)}

    @classmethod
    def from_json(cls, doc: dict) -> PredictedFigures:
        return cls(_number(doc["mean_mm"]), _number(doc["rms_mm"]), _number(doc["max_mm"]), _tuple(doc.get("mean_mm_5_95")))


@dataclass(frozen=True)
class Prediction(PredictedFigures):
    """What the parameter uncertainty predicts on the held-out poses (optim/uncertainty.py ``predict``).

    The figures include the measurement noise ``noise_mm`` (mm per axis, from ``noise_source``);
    ``truth`` is the same without it (against the true positions). ``parameter_sigma``: which
    sigma the covariance is scaled with, when that is worth saying; ``at``: set when the
    covariance belongs to a least-squares polish, not to the method's answer. ``widened_by``: set
    when the misfit test flagged the fit: the factor sigma-hat / sigma the 5-95 % ranges were
    widened by about their means (optim/uncertainty.py ``widen_under_misfit``).
    """

    noise_mm: float | None = None
    noise_source: str = ""
    truth: PredictedFigures | None = None
    parameter_sigma: str | None = None
    at: str | None = None
    widened_by: float | None = None

    def to_json(self) -> dict:
        doc = {**super().to_json(), "noise_mm": self.noise_mm, "noise_source": self.noise_source}
        if self.truth is not None:
            doc["truth"] = self.truth.to_json()
        for key in ("parameter_sigma", "at", "widened_by"):
            if getattr(self, key) is not None:
                doc[key] = getattr(self, key)
        return doc

    @classmethod
    def from_json(cls, doc: dict) -> Prediction:
        figures = PredictedFigures.from_json(doc)
        truth = doc.get("truth")
        return cls(
            figures.mean_mm, figures.rms_mm, figures.max_mm, figures.mean_mm_5_95, noise_mm=_number(doc.get("noise_mm")),
            noise_source=doc.get("noise_source", ""), truth=None if truth is None else PredictedFigures.from_json(truth),
            parameter_sigma=doc.get("parameter_sigma"), at=doc.get("at"), widened_by=_number(doc.get("widened_by")),
        )


@dataclass(frozen=True)
class Validation(ErrorFigures):
    """Held-out figures: the calibrated model against the held-out measurements, mm.

    ``n``: held-out measured points; ``truth``: the same against the true positions (simulated
    data, no measurement noise; with joint effects, where the arm really was: sim/campaign.py); ``predicted``: what the uncertainty predicts beside them
    (sigma-hat); ``predicted_at_stated_sigma``: the same with the stated noise sigma, when one is stated;
    ``rot_rms_deg``: full-pose rows only, the RMS angle between predicted and measured probe frames, deg.
    """

    n: int = 0
    truth: ErrorFigures | None = None
    predicted: Prediction | None = None
    predicted_at_stated_sigma: Prediction | None = None
    rot_rms_deg: float | None = None

    def to_json(self) -> dict:
        doc = {"n": self.n, **super().to_json()}
        if self.rot_rms_deg is not None:  # beside rms_mm; position-only files keep their keys
            doc = {**{k: v for k, v in doc.items() if k != "max_mm"}, "rot_rms_deg": self.rot_rms_deg, "max_mm": doc["max_mm"]}
        if self.truth is not None:
            doc["truth"] = self.truth.to_json()
        if self.predicted is not None:
            doc["predicted"] = self.predicted.to_json()
        if self.predicted_at_stated_sigma is not None:
            doc["predicted_at_stated_sigma"] = self.predicted_at_stated_sigma.to_json()
        return doc

    @classmethod
    def from_json(cls, doc: dict) -> Validation:
        part = lambda key, kind: None if doc.get(key) is None else kind.from_json(doc[key])  # noqa: E731
        return cls(
            _number(doc["mean_mm"]), _number(doc["rms_mm"]), _number(doc["max_mm"]), n=int(doc.get("n", 0)),
            truth=part("truth", ErrorFigures), predicted=part("predicted", Prediction),
            predicted_at_stated_sigma=part("predicted_at_stated_sigma", Prediction), rot_rms_deg=_number(doc.get("rot_rms_deg")),
        )


# result.json keys in file order: (key, kind); kind "opt" fields are written only when set
_LISTS = ("identified", "not_identified", "searched", "history", "history_mean")
_OPTIONAL_BEFORE_EXTRA = ("selection", "frames", "history_pheromone", "history_diversity", "history_nfev", "robust", "validation", "parameter_error")
_OPTIONAL_AFTER_EXTRA = ("misfit", "verdict", "warnings", "calibrated_arm")


@dataclass(frozen=True)
class CalibrationRecord:
    """One calibration's result.json (docs/design.md, "Result JSON"), typed.

    Lengths mm, angles rad. ``parameters``: every entry of x by name; ``error_table``: (J, 4)
    rows of the DH-table models (None otherwise); ``history*``: per iteration (eq. (1), mm;
    ``history_nfev`` cumulative evaluations); ``extra``: what the caller recorded beside the
    calibration (dataset, robot, noise, model selection, columns), in its order.
    """

    method: str
    model: str
    seed: int
    config: dict
    fitness_mm: float | None
    mean_mm: float | None
    rms_mm: float | None
    max_mm: float | None
    n_poses: int
    n_targets: int
    n_rows: int
    parameters: dict[str, float | None]
    identified: tuple[str, ...]
    not_identified: tuple[str, ...]
    searched: tuple[str, ...]
    model_description: dict
    identifiability: dict
    uncertainty: dict
    history: tuple[float | None, ...]
    history_mean: tuple[float | None, ...]
    nfev: int
    nit: int
    status: str
    message: str
    wall_s: float
    calsim_version: str
    error_table: tuple[tuple[float | None, ...], ...] | None = None
    selection: dict | None = None
    frames: dict | None = None
    history_pheromone: tuple[float | None, ...] | None = None
    history_diversity: tuple[float | None, ...] | None = None
    history_nfev: tuple[int, ...] | None = None
    robust: dict | None = None
    validation: Validation | None = None
    parameter_error: dict | None = None
    extra: dict = field(default_factory=dict)
    misfit: dict | None = None
    verdict: dict | None = None  # the one conclusion (optim/verdict.py Verdict.to_dict()); absent from files written before it
    warnings: tuple[str, ...] = ()
    calibrated_arm: dict | None = None
    schema_version: int = SCHEMA_VERSION

    def to_json(self) -> dict:
        """The result.json content, JSON-ready, keys in the file's order."""
        doc: dict[str, Any] = {"method": self.method, "model": self.model, "seed": self.seed, "config": self.config}
        if self.error_table is not None:
            doc["error_table"] = [list(row) for row in self.error_table]
        for name in ("fitness_mm", "mean_mm", "rms_mm", "max_mm", "n_poses", "n_targets", "n_rows", "parameters", "identified",
                     "not_identified", "searched", "model_description", "identifiability", "uncertainty", "history", "history_mean",
                     "nfev", "nit", "status", "message", "wall_s", "calsim_version"):
            doc[name] = getattr(self, name)
        for name in _OPTIONAL_BEFORE_EXTRA:
            value = getattr(self, name)
            if value is not None:
                doc[name] = value.to_json() if isinstance(value, Validation) else value
        doc.update(self.extra)
        for name in _OPTIONAL_AFTER_EXTRA:
            value = getattr(self, name)
            if value:
                doc[name] = value
        doc["schema_version"] = self.schema_version
        return json_safe(doc)

    @classmethod
    def from_json(cls, doc: dict) -> CalibrationRecord:
        """A result.json's content; files without ``schema_version`` (written before it) read as version 1.

        Raises KeyError / TypeError / ValueError for a document that is not a calibration result."""
        check_schema(doc, "result file")
        known = {f.name for f in fields(cls)} - {"extra"}
        values = {k: v for k, v in doc.items() if k in known}
        for name in (*_LISTS, "warnings", "history_pheromone", "history_diversity", "history_nfev", "error_table"):
            if name in values:
                values[name] = _tuple(values[name])
        if values.get("validation") is not None:
            values["validation"] = Validation.from_json(values["validation"])
        values["schema_version"] = SCHEMA_VERSION
        return cls(**values, extra={k: v for k, v in doc.items() if k not in known})

    @property
    def x(self) -> np.ndarray:
        """(P,) the parameter vector in the record's order (None entries, non-finite numbers, as nan)."""
        return np.array([np.nan if v is None else v for v in self.parameters.values()], float)


# --- what a comparison produces (optim/studies/compare.py; compare.json) ---------------------------


def milestone_key(level_mm: float) -> str:
    """'1mm', '0.1mm': a milestone level as compare.json / compare.csv name it."""
    return f"{level_mm:g}mm"


@dataclass(frozen=True)
class Milestone:
    """Evaluations until the best eq. (1) first reached ``level_mm``: the median over the runs that did (None: none did)."""

    level_mm: float
    evals_median: float | None
    runs_reached: int


@dataclass(frozen=True)
class MethodSummary:
    """One method over a comparison's seeded runs: eq. (1) mm, held-out mean mm, wall s, evaluations, milestones."""

    method: str
    runs: int
    fitness_mean: float
    fitness_std: float  # ddof 1; 0 for one run
    fitness_best: float
    fitness_worst: float
    validation_mean_mm: float | None  # mean over the runs of the held-out mean error (None without held-out data)
    validation_truth_mean_mm: float | None  # the same against the true positions (simulated data)
    wall_s_median: float
    nfev_median: int
    nfev_max: int
    milestones: tuple[Milestone, ...]
    seed_table3: float | None  # the seed's Table 3 figure for the method, if it has one
    fitness_runs: tuple[float, ...]  # eq. (1) of each run, in seed order

    def milestone(self, level_mm: float) -> Milestone | None:
        return next((m for m in self.milestones if m.level_mm == level_mm), None)

    def to_json(self) -> dict:
        """A compare.json ``methods`` entry (and a compare.csv row without ``fitness_runs``)."""
        doc = {name: getattr(self, name) for name in ("method", "runs", "fitness_mean", "fitness_std", "fitness_best", "fitness_worst",
                                                      "validation_mean_mm", "validation_truth_mean_mm", "wall_s_median", "nfev_median", "nfev_max")}
        for m in self.milestones:
            key = milestone_key(m.level_mm)
            doc[f"evals_to_{key}_median"] = m.evals_median
            doc[f"runs_to_{key}"] = m.runs_reached
        return {**doc, "seed_table3": self.seed_table3, "fitness_runs": list(self.fitness_runs)}

    @classmethod
    def from_json(cls, doc: dict) -> MethodSummary:
        levels = [k[len("runs_to_"):-len("mm")] for k in doc if k.startswith("runs_to_") and k.endswith("mm")]
        marks = tuple(Milestone(float(v), doc.get(f"evals_to_{v}mm_median"), int(doc[f"runs_to_{v}mm"])) for v in levels)
        plain = {f.name: doc[f.name] for f in fields(cls) if f.name not in ("milestones", "fitness_runs")}
        return cls(**plain, milestones=marks, fitness_runs=tuple(doc["fitness_runs"]))


@dataclass(frozen=True)
class RankSum:
    """Two-sided Wilcoxon rank-sum test of two methods' final eq. (1); ``lower``: the one with the lower median."""

    a: str
    b: str
    statistic: float
    p_value: float
    lower: str

    def to_json(self) -> dict:
        return {"a": self.a, "b": self.b, "statistic": self.statistic, "p_value": self.p_value, "lower": self.lower}

    @classmethod
    def from_json(cls, doc: dict) -> RankSum:
        return cls(doc["a"], doc["b"], doc["statistic"], doc["p_value"], doc["lower"])


@dataclass(frozen=True)
class ComparisonRecord:
    """compare.json: the title, runs per method, the budget (None: configured iterations), one summary per method, the tests."""

    title: str
    runs: int
    budget: int | None
    methods: tuple[MethodSummary, ...]
    ranksums: tuple[RankSum, ...] = ()
    schema_version: int = SCHEMA_VERSION

    def to_json(self) -> dict:
        return {"title": self.title, "runs": self.runs, "budget": self.budget, "methods": [m.to_json() for m in self.methods],
                "ranksums": [t.to_json() for t in self.ranksums], "schema_version": self.schema_version}

    @classmethod
    def from_json(cls, doc: dict) -> ComparisonRecord:
        """A compare.json's content; files without ``schema_version`` read as version 1."""
        check_schema(doc, "comparison file")
        return cls(doc["title"], int(doc["runs"]), doc["budget"], tuple(MethodSummary.from_json(m) for m in doc["methods"]),
                   tuple(RankSum.from_json(t) for t in doc["ranksums"]))
