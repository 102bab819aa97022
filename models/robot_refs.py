"""Robot references: how a URDF robot's chain is named in files and options.

A URDF robot is named by its file path plus the chosen links, ``FILE.urdf#tip=NAME`` or
``FILE.urdf#tip=NAME,base=NAME``. Sidecars, result.json and study.json record that string
(``Robot.source``), so a later command, or a resumed study, loads the same chain
(models/robot.py ``load_robot``). Presets and TOML paths are references of their own.

Any text is a legal URDF link name, and any text but NUL a file name, so both parts are kept
apart without guessing: in a link name ``%``, ``,``, ``=`` and ``#`` are written ``%25``,
``%2C``, ``%3D``, ``%23`` (``--tip-link 'tool,0'`` is ``tip=tool%2C0``, and the study's
comma-separated ``--robots`` list stays splittable); the fragment is what follows the *last*
``#`` after a name ending in ``.urdf``, so a ``#`` in the file name (``my#arm.urdf#tip=tool0``)
belongs to the path. A reference that ends in ``.urdf`` is a path without links.
"""

from __future__ import annotations

from urllib.parse import unquote

from calsim.files.exceptions import InputError

URDF_SUFFIX = ".urdf"
_ESCAPES = {"%": "%25", ",": "%2C", "=": "%3D", "#": "%23"}  # "%" first: the others' escapes contain it


def _quote(name: str) -> str:
    return "".join(_ESCAPES.get(c, c) for c in name)


def robot_ref(robot: str, tip_link: str | None = None, base_link: str | None = None) -> str:
    """``robot`` with the chain's links appended (``FILE.urdf#tip=...,base=...``); unchanged without links."""
    path, tip0, base0 = split_robot_ref(str(robot))
    tip, base = tip_link or tip0, base_link or base0
    if not tip and not base:
        return path
    if not path.lower().endswith(URDF_SUFFIX):
        raise InputError(f"--tip-link / --base-link choose the chain of a URDF robot (FILE.urdf); {path} is not one")
    return path + "#" + ",".join(f"{k}={_quote(v)}" for k, v in (("tip", tip), ("base", base)) if v)


def split_robot_ref(text: str) -> tuple[str, str | None, str | None]:
    """(path or preset, tip link, base link) of a robot reference."""
    text = str(text)
    path, sep, fragment = text.rpartition("#")
    if text.lower().endswith(URDF_SUFFIX) or not sep or not path.lower().endswith(URDF_SUFFIX):
        return text, None, None
    fields: dict[str, str] = {}
    for part in fragment.split(","):
        key, eq, value = part.partition("=")
        if not eq or key not in ("tip", "base") or key in fields or not value:
            raise InputError(
                f"robot reference {text!r}: after '#' give tip=LINK[,base=LINK] "
                "(write ',' '=' '#' '%' inside a link name as %2C %3D %23 %25)"
            )
        fields[key] = unquote(value)
    return path, fields.get("tip"), fields.get("base")


def robot_file(text: str) -> str:
    """The file (or preset name) part of a robot reference."""
    return split_robot_ref(text)[0]
