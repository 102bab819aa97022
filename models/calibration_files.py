"""Reading a calibration back: result.json (any model) or a calibrated robot TOML -> a CalibratedArm.

The one reader every command that takes a calibration calls (``compensate``, ``export-mjcf
--from``). What it reads:

- ``result.json`` with ``calibrated_arm`` (models/calibrated.py ``CalibratedArm.describe``): every
  identification model (dh, dh-hayati, joint-frames, offsets, +compliance, +gravity), with or
  without the base / tool frames estimated;
- an older ``result.json`` (before ``calibrated_arm``, or a several-target result, which has none):
  its DH ``error_table`` (J, 4) and tool offset; a non-DH result of that kind is refused (its terms
  are not in the file);
- a robot TOML written by calsim (``calibrated.toml``): its rows and its ``[calibration]`` table
  (models/calibrated.py ``arm_of_robot``).

The nominal robot is the one recorded in the file (a relative path as written, else relative to the
result file's folder: ``calibrate`` records it relative to where it ran), or ``robot`` when given; it must be the robot
the calibration was identified on: the same name and joint count and, for a URDF chain, the same
tip and base links and the same chain geometry (a ``--tip-link`` one link short of the identified
chain is refused, not silently compensated with another flange). Every problem is one InputError.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from calsim.files import documents
from calsim.files.exceptions import InputError
from calsim.files.limits import MAX_FILE_NUMBER

from .calibrated import CalibratedArm, arm_from_description, arm_of_robot
from .robot import Robot, load_robot, preset_names
from .robot_refs import URDF_SUFFIX, split_robot_ref

TOML_SUFFIX = ".toml"
_ARM_ARRAYS = ("tool_offset_mm", "dh_errors", "base", "placements", "registration", "gravity", "compliance_urad_per_nm", "gravity_terms_urad")


def read_calibration(path, robot: str | None = None) -> CalibratedArm:
    """The calibrated arm of ``path`` (result.json or a calibrated robot TOML); ``robot``: the nominal robot reference, checked."""
    path = Path(path)
    if path.suffix.lower() == TOML_SUFFIX:
        return arm_of_calibrated_toml(path, robot)
    doc = read_result(path)
    return arm_of_result(doc, result_robot(doc, robot, path), path)


def read_result(path) -> dict:
    """A calsim result.json with the fields the arm is built from checked: types, shapes, and numbers
    finite and within +-MAX_FILE_NUMBER (a hand-edited 1e299 would be written as it is)."""
    path = Path(path)
    doc = documents.read_json_file(path, f"no such result file: {path}")
    if not isinstance(doc, dict) or ("error_table" not in doc and "calibrated_arm" not in doc):
        raise InputError(f"{path}: not a calsim result (neither calibrated_arm nor error_table)")
    frames = doc.get("frames", {})
    tool = frames.get("tool", {}) if isinstance(frames, dict) else None
    arm = doc.get("calibrated_arm")
    checks = (
        ("error_table" not in doc or doc["error_table"] is None or _within(doc["error_table"], 2, 4), f"error_table must be rows of 4 numbers within {MAX_FILE_NUMBER:g}"),
        ("tool_offset_mm" not in doc or _within(doc["tool_offset_mm"], 1, 3), f"tool_offset_mm must be three numbers within {MAX_FILE_NUMBER:g} mm"),
        (isinstance(frames, dict) and isinstance(tool, dict), "frames and frames.tool must be objects"),
        (not isinstance(tool, dict) or tool.get("offset_mm") is None or _within(tool["offset_mm"], 1, 3), "frames.tool.offset_mm must be three numbers within 100000 mm"),
        (isinstance(doc.get("not_identified", []), list) and all(isinstance(n, str) for n in doc.get("not_identified", [])), "not_identified must be a list of names"),
        (all(isinstance(doc.get(k, ""), str) for k in ("robot", "robot_name")), "robot and robot_name must be strings"),
        (arm is None or isinstance(arm, dict), "calibrated_arm must be an object"),
        (not isinstance(arm, dict) or all(k not in arm or _within(arm[k], None, None) for k in _ARM_ARRAYS),
         f"calibrated_arm numbers must be finite and within {MAX_FILE_NUMBER:g}"),
    )
    for ok, what in checks:
        if not ok:
            raise InputError(f"{path}: {what}")
    return doc


def _within(value, ndim: int | None, width: int | None) -> bool:
    """A (width,) vector (ndim 1) or (rows, width) table (ndim 2) of finite numbers within +-MAX_FILE_NUMBER (None: any shape)."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return False
    shaped = ndim is None or (array.ndim == ndim and array.shape[-1] == width)
    return shaped and bool(np.all(np.abs(array) <= MAX_FILE_NUMBER))


def result_robot(doc: dict, robot: str | None, where) -> Robot:
    """The nominal robot a result was identified on; ``robot`` (a preset, TOML or URDF reference) must be that robot."""
    recorded_name = doc.get("robot_name")
    recorded_ref = resolved_robot_ref(doc.get("robot"), where)
    if robot is None:
        if recorded_ref is None:
            raise InputError(f"{where}: names no robot; give --robot")
        nominal = load_robot(recorded_ref)
        if recorded_name is not None and recorded_name != nominal.name:
            raise InputError(f"{where}: was identified on robot {recorded_name!r}, not {nominal.name!r} (the file {recorded_ref} changed?)")
    else:
        nominal = load_robot(robot)
        recorded = _loaded_or_none(recorded_ref)
        if recorded_name is None and recorded is not None:
            recorded_name = recorded.name
        if recorded_name is not None and recorded_name != nominal.name:
            raise InputError(f"{where}: was identified on robot {recorded_name!r}, not {nominal.name!r}")
        _check_chain(recorded_ref, recorded, nominal, where)
    if "calibrated_arm" not in doc:
        table = np.asarray(doc["error_table"], float)
        if table.shape != (nominal.n_joints, 4):
            raise InputError(f"{where}: error_table has shape {table.shape}, robot {nominal.name} needs {nominal.n_joints} rows of 4")
    if "tool_offset_mm" in doc:
        nominal = nominal.with_tool(doc["tool_offset_mm"])
    return nominal


def resolved_robot_ref(ref, where):
    """A recorded robot reference whose relative file path is found: as written (relative to the working
    folder, where ``calibrate`` ran), else relative to the result file's folder; a preset, an absolute path
    or a path found in neither place is returned unchanged (loading it then says what is missing)."""
    if not isinstance(ref, str) or where is None:
        return ref
    head = ref.partition("#")[0]
    path = head if head.lower().endswith(URDF_SUFFIX) else ref  # a URDF reference's file; a TOML path as it is
    if not path or ref in preset_names() or Path(path).is_absolute() or Path(path).is_file():
        return ref
    beside = Path(where).parent / path
    if not beside.is_file():
        return ref
    return str(beside) + ref[len(path):]  # the "#tip=...,base=..." fragment kept as recorded


def _loaded_or_none(ref) -> Robot | None:
    """The robot a recorded reference names, or None when it no longer loads (a file moved away)."""
    if not isinstance(ref, str):
        return None
    try:
        return load_robot(ref)
    except InputError:
        return None


def _chain_links(ref) -> tuple[str | None, str | None]:
    """(tip, base) links a recorded robot reference names (None: not named, or not a URDF reference)."""
    if not isinstance(ref, str):
        return None, None
    try:
        _, tip, base = split_robot_ref(ref)
    except InputError:
        return None, None
    return tip, base


def _check_chain(recorded_ref, recorded: Robot | None, nominal: Robot, where) -> None:
    """``nominal`` is the chain identified: same tip / base links, joint count and geometry (the tool aside)."""
    tip, base = _chain_links(recorded_ref)
    given_base, given_tip = nominal.links
    for role, want, got in (("tip", tip, given_tip), ("base", base, given_base)):
        if want and got and want != got:
            raise InputError(f"{where}: was identified on the chain with {role} link {want!r}, not {got!r} (give --{role}-link {want})")
    if recorded is None:
        return
    if recorded.n_joints != nominal.n_joints:
        raise InputError(f"{where}: was identified on a {recorded.n_joints}-joint chain, the robot given has {nominal.n_joints}")
    if replace(recorded, tool_offset_mm=(0.0, 0.0, 0.0)) != replace(nominal, tool_offset_mm=(0.0, 0.0, 0.0)):
        raise InputError(f"{where}: the robot given differs from the one it was identified on ({recorded_ref}): another chain or geometry")


def arm_of_result(doc: dict, nominal: Robot, where) -> CalibratedArm:
    """The calibrated arm a result exports: its ``calibrated_arm``, or for an older (or several-target) DH result its error table."""
    if "calibrated_arm" in doc:
        return arm_from_description(nominal, doc["calibrated_arm"], str(where))
    model = str(doc.get("model", "dh"))
    if doc.get("error_table") is None or model.split("+")[0] not in ("dh", "auto"):
        raise InputError(f"{where}: a {model!r} result written without calibrated_arm (an older calsim); calibrate again")
    tool = (doc.get("frames", {}).get("tool") or {}).get("offset_mm")
    arm = nominal if tool is None else nominal.with_tool(tool)
    return CalibratedArm(arm, np.asarray(doc["error_table"], float), not_determined=tuple(doc.get("not_identified", ())))


def arm_of_calibrated_toml(path, robot: str | None = None) -> CalibratedArm:
    """The calibrated arm of a calibrated robot TOML. Its DH rows are the calibrated ones; the nominal model
    (what programs were written for) is its [calibration] dh_errors away, or ``robot`` when given."""
    path = Path(path)
    loaded = load_robot(str(path))
    arm = arm_of_robot(loaded)
    if robot is None:
        if loaded.calibration is None:
            raise InputError(f"{path}: a plain DH robot file does not say which nominal robot it calibrates; give --robot NOMINAL")
        return arm
    nominal = load_robot(robot)
    name = arm.nominal.name.removesuffix("-calibrated")
    if nominal.name != name or nominal.n_joints != arm.n_joints:
        raise InputError(f"{path}: is a calibration of robot {name!r}, not {nominal.name!r}")
    same_frames = np.allclose(nominal.base, arm.nominal.base, rtol=0, atol=1e-9) and np.allclose(nominal.flange, arm.nominal.flange, rtol=0, atol=1e-9)
    if not same_frames or [j.kind for j in nominal.joints] != [j.kind for j in arm.nominal.joints]:
        raise InputError(f"{path}: the robot given has another base, flange or joint types than the calibrated one (another chain?)")
    rows = arm.nominal.dh + arm.dh_errors
    return replace(arm, nominal=nominal.with_tool(arm.nominal.tool), dh_errors=rows - nominal.dh)


__all__ = ["arm_of_calibrated_toml", "arm_of_result", "read_calibration", "read_result", "resolved_robot_ref", "result_robot"]
