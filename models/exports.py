"""Lazy public names for the packages' ``__init__``: a name's module is imported on first use.

So ``from calsim.models import load_robot`` works, while ``import calsim.models`` (which every
command does at start-up) does not pull in numba, scipy or mujoco.
"""

from __future__ import annotations

import sys
from importlib import import_module


def lazy_exports(package: str, table: dict[str, str]):
    """(__getattr__, __all__) for a package whose public names live in the modules of ``table``.

    A module is named relative to the package ("robot") or in full ("calsim.files.exceptions").
    """

    def __getattr__(name):
        if name in table:
            module = table[name] if table[name].startswith("calsim.") else f"{package}.{table[name]}"
            value = getattr(import_module(module), name)
            setattr(sys.modules[package], name, value)  # found directly from now on
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__, sorted(table)
