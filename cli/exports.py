"""The calibrated arm as files: robot TOML beside result.json, MJCF and URDF on request (every model)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from calsim.models.calibrated import CalibratedArm, arm_toml
from calsim.files.exceptions import InputError
from calsim.models.mjcf_view import viewing_spec
from calsim.models.world import World
from calsim.optim.records import CalibrationRecord, json_safe


def calibrated_path(result_json: Path) -> Path:
    """``calibrated.toml`` beside ``result.json``; ``<stem>-calibrated.toml`` beside any other name."""
    result_json = Path(result_json)
    if result_json.name in ("", ".."):
        return result_json  # no file name: the output check refuses it
    name = "calibrated.toml" if result_json.stem == "result" else f"{result_json.stem}-calibrated.toml"
    return result_json.with_name(name)


def viewing_xml(world: World) -> str:
    """MJCF text of ``world`` for people: tracker at its default placement, lights, a camera."""
    from calsim.sim.tracker import TrackerPlacement

    tracker = TrackerPlacement()
    return viewing_spec(world, tracker.position_mm, tracker.rotation).to_xml()


def exportable(doc_or_model: dict | str) -> bool:
    """True: every identification model's result is exported (models/calibrated.py), offsets included."""
    return True


def check_export_formats(model_name: str, urdf, mjcf=None) -> None:
    """A term a format cannot express is refused before any work (one line, never dropped); each
    modifier states what it can be written as (optim/idmodels: ``ModelSpec.refusal``)."""
    from calsim.optim.idmodels import get_model

    spec = get_model(model_name)
    for fmt, path, flag in (("urdf", urdf, "--export-urdf"), ("mjcf", mjcf, "--export-mjcf")):
        line = spec.refusal(fmt) if path is not None else None
        if line:
            raise InputError(f"{flag}: {line}")


def calibrated_arm_of(calibration):
    """(arm, minimum-norm info) the calibration exports: its minimum-norm solution (optim/exported.py)."""
    from calsim.optim.exported import exported_arm

    return exported_arm(calibration)


def calibration_files(calibration, *, toml: Path | None, mjcf: Path | None = None, urdf: Path | None = None) -> tuple[CalibrationRecord, dict[Path, str]]:
    """(record, texts): the calibration's record with the exported arm and the texts of the calibrated robot TOML / MJCF / URDF, keyed by path.

    The record gains ``calibrated_arm`` (the exported arm, read back by ``calsim compensate`` and
    ``export-mjcf --from``) unless several targets leave no single tool."""
    from calsim.models.urdf import export_urdf

    record = calibration.record
    notes = ()
    fixed = calibration.problem.selection.get("fixed", ())
    if fixed:  # --fix / --free: never identified, exported at nominal
        notes += (f"Held at nominal by --fix / --free (not identified): {', '.join(fixed)}",)
    if calibration.problem.frames.plate:  # several targets: no single tool; the DH part, and result.json for the plate
        arm = CalibratedArm(calibration.problem.robot, np.asarray(record.error_table, float), not_determined=record.not_identified)
        notes += ("The estimated placement of the target plate (result.json frames.tool: offsets_mm) is not part of a robot file.",)
    else:
        arm, kept = calibrated_arm_of(calibration)
        record = replace(record, calibrated_arm=json_safe({**arm.describe(), "minimum_norm_kept_mm": kept.kept_mm}))
    files = {}
    if toml is not None:
        files[Path(toml)] = arm_toml(arm, notes)
    if mjcf is not None:
        files[Path(mjcf)] = arm_mjcf(arm)
    if urdf is not None:
        files[Path(urdf)] = export_urdf(arm)
    return record, files


def arm_mjcf(arm: CalibratedArm) -> str:
    """The calibrated world for people and programs: the arm at full precision, tracker, lights, camera."""
    from calsim.models.mjcf_export import arm_spec, full_precision_xml
    from calsim.sim.tracker import TrackerPlacement

    tracker = TrackerPlacement()
    return full_precision_xml(viewing_spec(arm.world(), tracker.position_mm, tracker.rotation, spec=arm_spec(arm)))
