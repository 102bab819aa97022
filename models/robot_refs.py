"""Robot references: how a URDF robot's chain is named in files and options.

A URDF robot is named by its file path plus the chosen links, ``FILE.urdf#tip=NAME`` or
``FILE.urdf#tip=NAME,base=NAME``. Sidecars, result.json and study.json record that string
(``Robot.source``), so a later command, or a resumed study, loads the same chain
(models/robot.py ``load_robot``). Presets and TOML paths are references of their own.
"""

from __future__ import annotations

from calsim.files.exceptions import InputError

URDF_SUFFIX = ".urdf"


def robot_ref(robot: str, tip_link: str | None = None, base_link: str | None = None) -> str:
    """``robot`` with the chain's links appended (``FILE.urdf#tip=...,base=...``); unchanged without links."""
    path, tip0, base0 = split_robot_ref(str(robot))
    tip, base = tip_link or tip0, base_link or base0
    if not tip and not base:
        return path
    if not path.lower().endswith(URDF_SUFFIX):
        raise InputError(f"--tip-link / --base-link choose the chain of a URDF robot (FILE.urdf); {path} is not one")
    return path + "#" + ",".join(f"{k}={v}" for k, v in (("tip", tip), ("base", base)) if v)


def split_robot_ref(text: str) -> tuple[str, str | None, str | None]:
    """(path or preset, tip link, base link) of a robot reference."""
    path, sep, fragment = str(text).partition("#")
    if not sep or not path.lower().endswith(URDF_SUFFIX):
        return str(text), None, None
    fields = dict(part.split("=", 1) for part in fragment.split(",") if "=" in part)
    unknown = set(fields) - {"tip", "base"}
    if unknown or not fields:
        raise InputError(f"robot reference {text!r}: after '#' give tip=LINK[,base=LINK]")
    return path, fields.get("tip"), fields.get("base")


def robot_file(text: str) -> str:
    """The file (or preset name) part of a robot reference."""
    return split_robot_ref(text)[0]
