"""A held-out set must measure the arm that was identified (issue 17, defect 8).

A validation file measured on another robot (its sidecar names another arm), or simulated on
another world (both sidecars carry the truth, and it differs: another error set or
``--error-seed``), would report a validation error of the wrong arm (1358.8 mm for kr10r1420 data
against a kr10-paper calibration) without a word. ``calibrate`` (optim/studies/calibrate_spec.py) and ``compare`` refuse it
before any work. Files without a sidecar, or a real measurement (no truth) beside a simulated one, are
not compared: nothing says they differ.
"""

from __future__ import annotations

import math
from pathlib import Path

from calsim.files.exceptions import InputError
from calsim.models.dataset import sidecar_path
from calsim.models.robot import Robot, load_robot, preset_names

SAME_ARM_MM, SAME_ARM_DEG = 10.0, 5.0  # a calibration corrects a nominal table by far less than this


def same_arm(a: Robot, b: Robot) -> bool:
    """Whether two robot files describe the same arm: equal joint count, convention and signs, and DH
    lengths / angles within SAME_ARM_MM / SAME_ARM_DEG. So a calibrated robot (``calibrated.toml``)
    agrees with its nominal, while another arm (kr10r1420 against kr10-paper) does not; masses and
    joint ranges are not geometry and are not compared.
    """
    if a.n_joints != b.n_joints or a.convention != b.convention:
        return False
    for ja, jb in zip(a.joints, b.joints):
        turn = [math.remainder(x - y, 2 * math.pi) for x, y in ((ja.alpha_rad, jb.alpha_rad), (ja.theta_offset_rad, jb.theta_offset_rad))]
        if ja.sign != jb.sign or max(abs(ja.a_mm - jb.a_mm), abs(ja.d_mm - jb.d_mm)) > SAME_ARM_MM:
            return False
        if max(abs(t) for t in turn) > math.radians(SAME_ARM_DEG):
            return False
    return True


TRUTH_KEYS = ("true_world", "true_error_table")  # the sidecar's description of the simulated arm


def _named_robot(meta: dict, source: Path) -> Robot | None:
    """The robot a sidecar names, loaded (preset, absolute path, or a path beside the sidecar); None if it names none or cannot be found."""
    named = meta.get("robot")
    if not isinstance(named, str) or not named:
        return None
    candidates = [named] if named in preset_names() or Path(named).is_absolute() else [named, str(sidecar_path(source).parent / named)]
    for candidate in candidates:
        if candidate in preset_names() or Path(candidate).is_file():
            return load_robot(candidate)
    return None


def check_same_campaign_arm(arm: Robot, dataset, data: Path, held_out, validate: Path) -> None:
    """Refuse a held-out set whose sidecar names another arm than ``arm`` or another simulated world than ``dataset``'s."""
    named = held_out.meta.get("robot")
    robot = _named_robot(held_out.meta, validate)
    if robot is not None and not same_arm(robot, arm):
        raise InputError(
            f"--validate {validate}: its sidecar names robot {named!r}, another arm than {arm.name!r} of {data}; "
            "a held-out set must measure the arm that was identified"
        )
    if robot is None and named and dataset.meta.get("robot") and named != dataset.meta["robot"]:
        raise InputError(f"--validate {validate}: its sidecar names robot {named!r}, {data}'s names {dataset.meta['robot']!r}; a held-out set must measure the same arm")
    for key in TRUTH_KEYS:
        if key in held_out.meta and key in dataset.meta and held_out.meta[key] != dataset.meta[key]:
            raise InputError(
                f"--validate {validate} was simulated on another arm than {data} (their sidecars' {key} differ: "
                "another --errors or --error-seed); a held-out set must measure the same arm"
            )
