"""Canonical forms of a study's axis values (see spec.py's table), and their checks.

Each ``canonical_*`` turns what a user wrote (an option's text, a TOML value) into the one form
study.json, results.csv and the run hashes use, or raises InputError before any run.
"""

from __future__ import annotations

import math

from calsim.models.error_sets import ERROR_SET_NAMES, SEED_ANGLE_RAD, SEED_LENGTH_MM
from calsim.files.exceptions import InputError
from calsim.files.limits import MAX_POSES, POSES_WHY, check_seed
from calsim.optim.idmodels import get_model
from calsim.optim.registry import METHODS
from calsim.sim.compliance import PRESETS, Compliance


def _number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            value = float(str(value).strip())
        except ValueError:
            raise InputError(f"{what}: {value!r} is not a number") from None
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{what}: {value} is not a finite number")
    return value


def _non_negative(value, what: str) -> float:
    value = _number(value, what)
    if value < 0:
        raise InputError(f"{what} must be >= 0, got {value:g}")
    return value


MAX_TOOL_MM = 100_000.0  # the command line's --tool-offset range (cli/options.py MAX_VECTOR_MM)


def canonical_tool(value) -> str:
    if isinstance(value, str) and value.strip() == "robot":
        return "robot"
    if isinstance(value, str) and ";" in value:  # several targets per pose
        targets = [t for t in value.split(";") if t.strip()]
        if len(targets) < 2:
            raise InputError(f"several targets need at least two 'x,y,z' offsets separated by ';', got {value!r}")
        return ";".join(canonical_tool(t) for t in targets)
    parts = value.split(",") if isinstance(value, str) else value
    if not isinstance(parts, (list, tuple)) or len(parts) != 3:
        raise InputError(f"tool offset must be 'robot' or three numbers x,y,z in mm, got {value!r}")
    numbers = [_number(v, "tool offset") for v in parts]
    if max(abs(v) for v in numbers) > MAX_TOOL_MM:
        raise InputError(f"tool offset must lie within {MAX_TOOL_MM:g} mm, got {value!r} (positions beyond 100 m describe no cell)")
    return ",".join(repr(v) for v in numbers)


SEEDED_SETS = ("random", "realistic")  # error sets drawn from a seed: canonical "name:SEED[...]"


def _seed_of(text: str, name: str) -> int:
    try:
        seed = int(text)
    except ValueError:
        raise InputError(f"error set {name}: seed must be an integer, got {text!r}") from None
    return check_seed(seed, f"error set {name}: seed")


def canonical_errors(value) -> list[str]:
    """One error-set entry -> canonical strings (a table with ``seeds`` gives several).

    ``random`` -> "random:SEED:LENGTH_MM:ANGLE_RAD" (seed 0 and the seed's bounds by default);
    ``realistic`` -> "realistic:SEED" (seed 0 by default; its tolerances are fixed, models/error_sets.py).
    """
    if isinstance(value, dict):
        unknown = set(value) - {"set", "seed", "seeds", "length_mm", "angle_rad"}
        if unknown:
            raise InputError(f"error set: unknown key(s) {', '.join(sorted(unknown))}")
        name = value.get("set")
        if name not in SEEDED_SETS:
            if set(value) != {"set"}:
                raise InputError(f"error set {name!r} takes no seed or magnitudes")
            return canonical_errors(name)
        if name == "realistic" and set(value) & {"length_mm", "angle_rad"}:
            raise InputError("error set 'realistic' takes a seed, no magnitudes (its tolerances are fixed)")
        seed_list = value.get("seeds", [value.get("seed", 0)])
        if not isinstance(seed_list, list) or not seed_list:
            raise InputError(f"error set {name}: 'seeds' must be a non-empty list of integers")
        if name == "realistic":
            return [canonical_errors(f"realistic:{s}")[0] for s in seed_list]
        length = value.get("length_mm", SEED_LENGTH_MM)
        angle = value.get("angle_rad", SEED_ANGLE_RAD)
        return [canonical_errors(f"random:{s}:{length}:{angle}")[0] for s in seed_list]
    if not isinstance(value, str):
        raise InputError(f"error set must be a name or a table, got {value!r}")
    name, *rest = value.strip().split(":")
    if name not in ERROR_SET_NAMES:
        raise InputError(f"unknown error set {name!r}; choose from {', '.join(ERROR_SET_NAMES)}")
    if name not in SEEDED_SETS:
        if rest:
            raise InputError(f"error set {name!r} takes no parameters, got {value!r}")
        return [name]
    if name == "realistic":
        if len(rest) > 1:
            raise InputError(f"error set realistic takes realistic[:SEED], got {value!r}")
        return [f"realistic:{_seed_of(rest[0], name) if rest else 0}"]
    if len(rest) > 3:
        raise InputError(f"error set random takes random:SEED[:LENGTH_MM[:ANGLE_RAD]], got {value!r}")
    seed = _seed_of(rest[0], name) if rest else 0
    length = _non_negative(rest[1] if len(rest) > 1 else SEED_LENGTH_MM, "random error length bound (mm)")
    angle = _non_negative(rest[2] if len(rest) > 2 else SEED_ANGLE_RAD, "random error angle bound (rad)")
    return [f"random:{seed}:{length!r}:{angle!r}"]


MAX_NOISE_MM = 1000.0  # the command line's --noise-mm range (cli/options.py)


def canonical_noise(value):
    if isinstance(value, str) and value.strip() == "tracker":
        return "tracker"
    sigma = _non_negative(value, "noise sigma (mm)")
    if sigma > MAX_NOISE_MM:
        raise InputError(f"noise sigma (mm) must be at most {MAX_NOISE_MM:g}, got {sigma:g} (a noise sigma above 1 m describes no measurement)")
    return sigma


def canonical_poses(value) -> int:
    number = _number(value, "pose count")
    if number != int(number) or number < 1 or number > MAX_POSES:
        raise InputError(f"pose count must be an integer from 1 to {MAX_POSES}, got {value!r} ({POSES_WHY})")
    return int(number)


def canonical_method(value) -> str:
    name = str(value).strip()
    if name not in METHODS:
        raise InputError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return name


def canonical_model(value) -> str:
    return get_model(str(value).strip()).name


def canonical_compliance(value, custom: dict) -> str:
    """'off', a preset name, or a custom table {name, stiffness_nm_per_rad, link_mass_kg[, payload_com_mm]} (added to ``custom``, name -> Compliance)."""
    if isinstance(value, dict):
        unknown = set(value) - {"name", "stiffness_nm_per_rad", "link_mass_kg", "payload_com_mm"}
        if unknown:
            raise InputError(f"compliance table: unknown key(s) {', '.join(sorted(unknown))}")
        name = value.get("name")
        if not isinstance(name, str) or not name or name == "off" or name in PRESETS:
            raise InputError("a custom compliance table needs a 'name' that is not 'off' or a preset name")
        lists = {key: value.get(key, default) for key, default in (("stiffness_nm_per_rad", []), ("link_mass_kg", []), ("payload_com_mm", [0.0, 0.0, 100.0]))}
        if not all(isinstance(v, list) for v in lists.values()) or not lists["stiffness_nm_per_rad"]:
            raise InputError(f"compliance {name!r}: needs lists stiffness_nm_per_rad and link_mass_kg, one number per joint")
        numbers = {key: tuple(_number(v, f"compliance {name!r}: {key}") for v in vals) for key, vals in lists.items()}
        custom[name] = Compliance(name, numbers["stiffness_nm_per_rad"], numbers["link_mass_kg"], 0.0, numbers["payload_com_mm"])  # payload: its own axis
        return name
    name = str(value).strip()
    if name != "off" and name not in PRESETS and name not in custom:
        raise InputError(f"unknown compliance {name!r}; choose from off, {', '.join(PRESETS)} or give a table")
    return name

