"""The calibrated arm as files: robot TOML beside result.json, MJCF and URDF on request (every model)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from calsim.files import documents
from calsim.models.calibrated import CalibratedArm, arm_from_description, arm_toml
from calsim.files.exceptions import InputError
from calsim.files.limits import MAX_FILE_NUMBER
from calsim.models.mjcf_view import viewing_spec
from calsim.models.world import World
from calsim.models.robot import Robot, load_robot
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
    from calsim.models.urdf import arm_urdf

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
        files[Path(urdf)] = arm_urdf(arm)
    return record, files


def arm_mjcf(arm: CalibratedArm) -> str:
    """The calibrated world for people and programs: the arm at full precision, tracker, lights, camera."""
    from calsim.models.mjcf_export import arm_spec, full_precision_xml
    from calsim.sim.tracker import TrackerPlacement

    tracker = TrackerPlacement()
    return full_precision_xml(viewing_spec(arm.world(), tracker.position_mm, tracker.rotation, spec=arm_spec(arm)))


def read_result(path: Path) -> dict:
    """A result.json to export from, with the fields the exports read checked: types, shapes, and
    numbers finite and within +-MAX_FILE_NUMBER (a hand-edited 1e299 would be written as it is)."""
    path = Path(path)
    doc = documents.read_json_file(path, f"no such result file: {path}")
    if not isinstance(doc, dict) or "error_table" not in doc:
        raise InputError(f"{path}: not a calsim result (no error_table)")
    frames = doc.get("frames", {})
    tool = frames.get("tool", {}) if isinstance(frames, dict) else None
    checks = (
        (_within(doc["error_table"], 2, 4), f"error_table must be rows of 4 numbers within {MAX_FILE_NUMBER:g}"),
        ("tool_offset_mm" not in doc or _within(doc["tool_offset_mm"], 1, 3), f"tool_offset_mm must be three numbers within {MAX_FILE_NUMBER:g} mm"),
        (isinstance(frames, dict) and isinstance(tool, dict), "frames and frames.tool must be objects"),
        (not isinstance(tool, dict) or tool.get("offset_mm") is None or _within(tool["offset_mm"], 1, 3), "frames.tool.offset_mm must be three numbers within 100000 mm"),
        (isinstance(doc.get("not_identified", []), list) and all(isinstance(n, str) for n in doc.get("not_identified", [])), "not_identified must be a list of names"),
        (all(isinstance(doc.get(k, ""), str) for k in ("robot", "robot_name")), "robot and robot_name must be strings"),
    )
    for ok, what in checks:
        if not ok:
            raise InputError(f"{path}: {what}")
    return doc


def _within(value, ndim: int, width: int) -> bool:
    """A (width,) vector (ndim 1) or (rows, width) table (ndim 2) of finite numbers within +-MAX_FILE_NUMBER."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    return array.ndim == ndim and array.shape[-1] == width and bool(np.all(np.abs(array) <= MAX_FILE_NUMBER))


def robot_for_result(doc: dict, robot: str | None, where) -> Robot:
    """The nominal robot a result was identified on; ``robot`` (a preset or file) must be that robot."""
    recorded = doc.get("robot_name")
    if robot is None:
        if "robot" not in doc:
            raise InputError(f"{where}: names no robot; give --robot")
        arm = load_robot(doc["robot"])
    else:
        arm = load_robot(robot)
        if recorded is None and "robot" in doc:
            try:
                recorded = load_robot(doc["robot"]).name
            except InputError:
                recorded = None
    if recorded is not None and recorded != arm.name:
        raise InputError(f"{where}: was identified on robot {recorded!r}, not {arm.name!r}")
    try:
        table = np.asarray(doc["error_table"], float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: error_table is not a table of numbers") from None
    if table.shape != (arm.n_joints, 4):
        raise InputError(f"{where}: error_table has shape {table.shape}, robot {arm.name} needs {arm.n_joints} rows of 4")
    if "tool_offset_mm" in doc:
        arm = arm.with_tool(doc["tool_offset_mm"])
    return arm


def arm_for_result(doc: dict, nominal: Robot, where) -> CalibratedArm:
    """The calibrated arm a result exports (its ``calibrated_arm``; a DH error table for older results)."""
    if "calibrated_arm" in doc:
        return arm_from_description(nominal, doc["calibrated_arm"], str(where))
    tool = (doc.get("frames", {}).get("tool") or {}).get("offset_mm")
    arm = nominal if tool is None else nominal.with_tool(tool)
    return CalibratedArm(arm, np.asarray(doc["error_table"], float), not_determined=tuple(doc.get("not_identified", ())))
