"""Typed records of a study: a finished run, what ``run_study`` did, and the summary of a folder.

``RunRow``: one finished run as the row ``results.csv`` stores. The field names are the column
names of ``results.csv`` (results.py writes them in this order, then a checksum), so a row reads
the same in code, in the file and in a spreadsheet. Missing numbers are None (an empty cell);
``status`` is the identifier's ``StopReason``, or ``StopReason.FAILED`` for a run that raised (its
message is in ``error``).

``StudyOutcome``: the counts ``run_study`` returns. ``StudySummary`` (its ``CellSummary`` rows of
``Quartiles`` and its ``EffectComparison`` rows): what summary.py computes from a folder;
``summary.json`` is ``StudySummary.to_json()``, with its schema version in ``"format"``. The study
definition itself is definition.py's ``Study``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from calsim.files.exceptions import InputError
from calsim.optim.result import StopReason

from .definition import Study

TIMINGS = ("identify_wall_s", "wall_s")  # the only fields allowed to differ between executions


@dataclass(frozen=True)
class RunRow:
    run_id: str  # hash of the run's axis values and repeat (spec.run_id)
    # axis values (spec.AXES), canonical
    robot: str = ""
    tool_offset_mm: str = ""  # "robot" or "x,y,z"
    errors: str = ""
    noise: float | str | None = None  # isotropic sigma mm, or "tracker"
    poses: int | None = None
    method: str = ""
    model: str = "dh"  # identification model (optim/idmodels); the column exists only in studies that vary it
    compliance: str = ""
    payload_kg: float | None = None
    encoder_step_deg: float | None = None
    backlash_deg: float | None = None
    repeat: int | None = None
    data_seed: int | None = None  # poses, noise, held-out poses
    method_seed: int | None = None  # the identifier's rng
    status: StopReason = StopReason.FAILED
    # metrics, mm unless named otherwise
    fitness_mm: float | None = None  # seed eq. (1) on the identification poses
    rms_mm: float | None = None  # RMS position error on the identification poses
    val_mean_mm: float | None = None  # held-out poses, against the noise-free true positions
    val_rms_mm: float | None = None
    val_max_mm: float | None = None
    mismatch_mm: float | None = None  # held-out mean error of the true geometry itself: the non-geometric part
    noise_sigma_mm: float | None = None  # per-axis equivalent sigma of the noise model at the identification points
    param_rms_position_mm: float | None = None  # identifiable parameter error, first-order effect at the targets
    param_rms_length_mm: float | None = None
    param_rms_angle_rad: float | None = None
    misfit_sigma_ratio: float | None = None  # misfit test (optim/misfit.py): sigma-hat / the noise model's sigma; empty if noise-free
    misfit_p_value: float | None = None  # its chi-square p-value (small: the model does not explain the data)
    nfev: int | None = None
    nit: int | None = None
    identify_wall_s: float | None = None
    wall_s: float | None = None
    error: str = ""  # exception text of a failed run

    @property
    def failed(self) -> bool:
        return self.status is StopReason.FAILED

    def timeless(self) -> RunRow:
        """The row without its wall times: equal for two executions of the same run."""
        cleared: dict = {k: None for k in TIMINGS}  # the timing fields, all Optional
        return replace(self, **cleared)

    def to_dict(self) -> dict:
        return {**asdict(self), "status": self.status.name}

    def to_json(self) -> dict:
        """The row as a JSON object (its file form is the results.csv line, results.encode_row)."""
        return self.to_dict()

    @classmethod
    def from_json(cls, doc: dict) -> RunRow:
        return cls(**{**doc, "status": StopReason[doc["status"]]})


FIELDS = tuple(f.name for f in fields(RunRow))
INT_FIELDS = frozenset({"poses", "repeat", "data_seed", "method_seed", "nfev", "nit"})
FLOAT_FIELDS = frozenset(
    {"payload_kg", "encoder_step_deg", "backlash_deg", "misfit_sigma_ratio", "misfit_p_value", *TIMINGS}
    | {f for f in FIELDS if f.endswith(("_mm", "_rad")) and f != "tool_offset_mm"}
)


def cell(value) -> str:
    """The text of one field in results.csv: floats with repr (read back exactly), None empty."""
    if value is None:
        return ""
    if isinstance(value, StopReason):
        return value.name
    if isinstance(value, float):
        return repr(value)
    return str(value)


def from_cells(cells: dict[str, str]) -> RunRow | None:
    """The row of decoded text cells, or None when a cell cannot be what its field holds."""
    values: dict = {}
    try:
        for name, text in cells.items():
            if name in INT_FIELDS:
                values[name] = int(text) if text != "" else None
            elif name in FLOAT_FIELDS:
                values[name] = float(text) if text != "" else None
            elif name == "noise":
                values[name] = None if text == "" else text if text == "tracker" else float(text)
            elif name == "status":
                values[name] = StopReason[text]
            else:
                values[name] = text
    except (ValueError, KeyError):
        return None
    return RunRow(**values)


@dataclass(frozen=True)
class StudyOutcome:
    """What ``run_study`` did to a folder: its runs, those already done before, those run now, and how many of these failed."""

    runs: int
    skipped: int = 0
    ran: int = 0
    failed: int = 0

    def to_json(self) -> dict:
        return {"runs": self.runs, "skipped": self.skipped, "ran": self.ran, "failed": self.failed}

    @classmethod
    def from_json(cls, doc: dict) -> StudyOutcome:
        return cls(int(doc["runs"]), int(doc["skipped"]), int(doc["ran"]), int(doc["failed"]))


@dataclass(frozen=True)
class Quartiles:
    """Median and interquartile range of one statistic over a cell's finished runs; None for no value."""

    median: float | None = None
    q25: float | None = None
    q75: float | None = None

    def to_json(self) -> dict:
        return {"median": self.median, "q25": self.q25, "q75": self.q75}

    @classmethod
    def from_json(cls, doc: dict) -> Quartiles:
        return cls(doc["median"], doc["q25"], doc["q75"])


STATS = ("val_mean_mm", "val_max_mm", "fitness_mm", "param_rms_position_mm", "mismatch_mm", "noise_sigma_mm", "wall_s", "nfev")  # RunRow fields a cell summarises


@dataclass(frozen=True)
class CellSummary:
    """One cell of a study (one combination of axis values) over its repeats; a row of summary.json's "cells"."""

    params: tuple[tuple[str, object], ...]  # (results.csv column, value) for every axis, spec.AXES order
    runs: int  # rows of the cell in results.csv
    failed: int
    val_mean_mm: Quartiles = Quartiles()  # held-out mean error, mm
    val_max_mm: Quartiles = Quartiles()
    fitness_mm: Quartiles = Quartiles()
    param_rms_position_mm: Quartiles = Quartiles()
    mismatch_mm: Quartiles = Quartiles()
    noise_sigma_mm: Quartiles = Quartiles()
    wall_s: Quartiles = Quartiles()  # timing: the only statistic that differs between executions
    nfev: Quartiles = Quartiles()
    floor_mm: float | None = None  # predicted noise floor of the held-out mean error (summary.noise_floor_mm)

    def param(self, column: str):
        return dict(self.params)[column]

    def to_json(self) -> dict:
        return {"params": dict(self.params), "runs": self.runs, "failed": self.failed, **{s: getattr(self, s).to_json() for s in STATS}, "floor_mm": self.floor_mm}

    @classmethod
    def from_json(cls, doc: dict) -> CellSummary:
        return cls(tuple(doc["params"].items()), doc["runs"], doc["failed"], **{s: Quartiles.from_json(doc[s]) for s in STATS}, floor_mm=doc["floor_mm"])


@dataclass(frozen=True)
class EffectComparison:
    """A cell with non-geometric joint effects on, against the same cell with them off and its noise floor (mm, medians)."""

    params: tuple[tuple[str, object], ...]
    on_mm: float
    off_mm: float | None = None  # None: the grid has no such cell
    floor_mm: float | None = None
    excess_over_floor_mm: float | None = None
    excess_over_off_mm: float | None = None
    mismatch_mm: float | None = None

    def to_json(self) -> dict:
        return {"params": dict(self.params), **{f.name: getattr(self, f.name) for f in fields(self)[1:]}}

    @classmethod
    def from_json(cls, doc: dict) -> EffectComparison:
        return cls(tuple(doc["params"].items()), **{f.name: doc[f.name] for f in fields(cls)[1:]})


SUMMARY_FORMAT = 1  # schema version of summary.json; a summary.json without "format" was written before it (same content)


@dataclass(frozen=True)
class StudySummary:
    """The summary of a study folder; summary.json is its ``to_json()``."""

    study: Study
    total_runs: int  # runs of the study's grid
    cells: tuple[CellSummary, ...] = ()
    effects: tuple[EffectComparison, ...] = ()
    ignored_rows: int = 0  # rows of results.csv that are no run of this study

    def to_json(self) -> dict:
        return {
            "format": SUMMARY_FORMAT, "study": self.study.to_json(), "total_runs": self.total_runs,
            "cells": [c.to_json() for c in self.cells], "effects": [e.to_json() for e in self.effects], "ignored_rows": self.ignored_rows,
        }

    @classmethod
    def from_json(cls, doc: dict) -> StudySummary:
        if doc.get("format", SUMMARY_FORMAT) != SUMMARY_FORMAT:
            raise InputError(f"summary format {doc.get('format')!r}, this calsim reads format {SUMMARY_FORMAT}")
        return cls(
            Study.from_json(doc["study"]), doc["total_runs"], tuple(CellSummary.from_json(c) for c in doc["cells"]),
            tuple(EffectComparison.from_json(e) for e in doc["effects"]), doc["ignored_rows"],
        )
