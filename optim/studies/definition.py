"""What a study is: its axes, its settings, and ``Study``, the typed definition ``study.json`` serialises.

``Study.to_json()`` is the content of ``study.json`` (written once, docs/studies.md) and
``Study.from_json`` reads it back; the code reads the typed fields, never the document. The file's
``"format"`` is its schema version (FORMAT, 1 since the first study folders), so every study.json
calsim has written reads unchanged. Two older layouts are kept exactly as they were written:

- no ``"budget"`` key: written before budgets existed; ``budget_written`` is False, the runs spend
  their configured iterations (``budget`` None) and ``to_json`` leaves the key out again;
- no ``"models"`` axis: a study that never varied the identification model (LATER_AXES); the axis is
  ``("dh",)`` in ``Study.axes`` and left out of the file at that default.

Building and checking a definition from raw input is spec.py's (``build_study``, ``check_definition``).
"""

from __future__ import annotations

from dataclasses import dataclass

from calsim.files.exceptions import InputError
from calsim.optim.budget import DEFAULT_BUDGET
from calsim.optim.defaults import DEFAULT_METHOD, DEFAULT_MODEL
from calsim.sim.compliance import PRESETS, Compliance

FORMAT = 1  # schema version of study.json
# (key in the file's [grid] table, column in results.csv, default values)
AXES = (
    ("robots", "robot", ["kr10-paper"]),
    ("tool_offsets_mm", "tool_offset_mm", ["robot"]),
    ("errors", "errors", ["table2"]),
    ("noise", "noise", ["tracker"]),  # the measuring commands' default too (cli/options.noise_model)
    ("poses", "poses", [20]),
    ("methods", "method", [DEFAULT_METHOD]),  # one default method across commands
    ("models", "model", [DEFAULT_MODEL]),  # identification models (docs/models.md)
    ("compliance", "compliance", ["off"]),
    ("payload_kg", "payload_kg", [10.0]),
    ("encoder_step_deg", "encoder_step_deg", [0.0]),
    ("backlash_deg", "backlash_deg", [0.0]),
)
AXIS_KEYS = tuple(a[0] for a in AXES)
AXIS_COLUMNS = tuple(a[1] for a in AXES)
AXIS_DEFAULTS = {key: default for key, _, default in AXES}
# Axes added after study files existed: study.json leaves them out at their default and run ids
# and seeds ignore them there, so a study written before they existed is byte for byte the same
# study, with the same runs and seeds (and results.csv keeps its older layout, results.py).
LATER_AXES = {"models": ("model", DEFAULT_MODEL)}
SETTINGS = {"seed": 0, "repeats": 3, "validation_poses": 200, "margin_deg": 5.0, "budget": DEFAULT_BUDGET}
# "budget": fitness evaluations per run of a global method (optim/budget.py); null ("paper") runs
# the configured iterations. A study.json without it was written before budgets existed and
# resumes with the configured iterations, as it was run.


@dataclass(frozen=True)
class Study:
    """A study definition: the canonical values of every axis, the settings and the custom compliance tables.

    ``axes``: (key of the [grid] table, canonical values) for every axis of AXES, in that order (an axis
    left out of study.json holds its default). ``compliance_models``: the custom tables a study file
    defined, by name in the compliance axis, with payload 0 (the payload is an axis of its own).
    """

    axes: tuple[tuple[str, tuple], ...]
    seed: int = SETTINGS["seed"]
    repeats: int = SETTINGS["repeats"]
    validation_poses: int = SETTINGS["validation_poses"]  # held-out poses per run
    margin_deg: float = SETTINGS["margin_deg"]  # poses are drawn this far inside the joint limits
    budget: int | None = SETTINGS["budget"]  # fitness evaluations of a global method's run; None: its configured iterations
    compliance_models: tuple[Compliance, ...] = ()
    budget_written: bool = True  # False: a study.json from before budgets (no "budget" key, budget None)

    def values(self, key: str) -> tuple:
        """The canonical values of the axis ``key`` (a key of the [grid] table, e.g. "noise")."""
        return dict(self.axes)[key]

    def varies(self, key: str) -> bool:
        return len(self.values(key)) > 1

    def compliance_model(self, name: str) -> Compliance | None:
        """The compliance of an axis value: None for "off", a custom table of this study, or a preset (payload as stored)."""
        if name == "off":
            return None
        custom = {model.name: model for model in self.compliance_models}
        return custom[name] if name in custom else PRESETS[name]

    @property
    def written_axes(self) -> tuple[str, ...]:
        """The axes study.json lists: every axis but a later one left at its default."""
        return tuple(key for key, values in self.axes if not (key in LATER_AXES and values == (LATER_AXES[key][1],)))

    def to_json(self) -> dict:
        """The content of study.json (key order as calsim has always written it)."""
        settings: dict[str, object] = {"seed": self.seed, "repeats": self.repeats, "validation_poses": self.validation_poses, "margin_deg": self.margin_deg}
        if self.budget_written:
            settings["budget"] = self.budget
        return {
            "format": FORMAT,
            **settings,
            "grid": {key: list(self.values(key)) for key in self.written_axes},
            "compliance_models": {model.name: model.describe() for model in self.compliance_models},
        }

    @classmethod
    def from_json(cls, doc: dict) -> Study:
        """The study of a study.json document (``to_json``'s inverse); InputError if it is not one.

        Only the structure is checked here; ``spec.check_definition`` also checks that the document is
        exactly what calsim writes for its own settings (a hand edit is refused there).
        """
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise InputError("not a study definition of this calsim version")
        grid, custom = doc.get("grid"), doc.get("compliance_models", {})
        if not isinstance(grid, dict) or not isinstance(custom, dict):
            raise InputError("'grid' and 'compliance_models' must be JSON objects")
        try:
            models = tuple(
                Compliance(name, tuple(m["stiffness_nm_per_rad"]), tuple(m["link_mass_kg"]), m["payload_kg"], tuple(m["payload_com_mm"]))
                for name, m in custom.items()
            )
            return cls(
                axes=tuple((key, tuple(grid.get(key, default))) for key, _, default in AXES),
                seed=doc["seed"], repeats=doc["repeats"], validation_poses=doc["validation_poses"], margin_deg=doc["margin_deg"],
                budget=doc.get("budget"), compliance_models=models, budget_written="budget" in doc,
            )
        except (KeyError, TypeError) as exc:
            raise InputError(f"not a valid study definition ({type(exc).__name__}: {exc})") from None
