"""The calibrated arm as files: robot TOML beside result.json, MJCF and URDF on request."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calsim.models.dataset import read_json_file
from calsim.models.calibrated import calibrated_robot, calibrated_toml
from calsim.models.exceptions import InputError
from calsim.models.limits import MAX_FILE_NUMBER
from calsim.models.mjcf_view import viewing_spec
from calsim.models.world import World
from calsim.models.robot import Robot, load_robot
from calsim.models.urdf import urdf_text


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
    """True when a result (or a model name) is a DH error table a robot file can hold."""
    if isinstance(doc_or_model, dict):
        return "error_table" in doc_or_model
    return doc_or_model.split("+")[0] in ("dh", "offsets")  # offsets: a dh table with dtheta / dd set


def _tool(doc: dict):
    """The identified target offset (DH frame J, mm) when the calibration estimated one (a plate of several has none)."""
    tool = doc.get("frames", {}).get("tool")
    return None if tool is None else tool.get("offset_mm")


def calibration_files(nominal: Robot, doc: dict, *, toml: Path | None, mjcf: Path | None = None, urdf: Path | None = None) -> dict[Path, str]:
    """Texts of the calibrated robot TOML / MJCF / URDF for a result document, keyed by path.

    Written for the models whose result is a DH error table (dh, dh+compliance; the compliance
    is not part of a robot file); the others' results stay in result.json (``exportable``)."""
    if not exportable(doc):
        return {}
    table = np.asarray(doc["error_table"], float)
    tool = _tool(doc)
    notes = []
    if "base" in doc.get("frames", {}):
        notes.append("The estimated base pose (result.json frames.base) is not part of a robot file.")
    if "offsets_mm" in doc.get("frames", {}).get("tool", {}):
        notes.append("The estimated placement of the target plate (result.json frames.tool: offsets_mm) is not part of a robot file.")
    files = {}
    if toml is not None:
        files[Path(toml)] = calibrated_toml(nominal, table, not_identified=doc.get("not_identified", ()), tool_offset_mm=tool, notes=notes)
    arm = nominal if tool is None else nominal.with_tool(tool)
    if mjcf is not None:
        files[Path(mjcf)] = viewing_xml(World.from_error_table(arm, table))
    if urdf is not None:
        files[Path(urdf)] = urdf_text(calibrated_robot(arm, table), name=f"{nominal.name}-calibrated")
    return files


def read_result(path: Path) -> dict:
    """A result.json to export from, with the fields the exports read checked: types, shapes, and
    numbers finite and within +-MAX_FILE_NUMBER (a hand-edited 1e299 would be written as it is)."""
    path = Path(path)
    doc = read_json_file(path, f"no such result file: {path}")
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
