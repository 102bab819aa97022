"""Choosing what is identified: ``--fix`` / ``--free`` glob patterns over a model's parameter names.

The patterns act on the identification model's own parameters (optim/idmodels); the frame
blocks asked for with ``--estimate`` (optim/frames.py) always stay free. A parameter matching a
``fix`` pattern is held at its nominal value (0) unless it also matches a ``free`` pattern;
``free`` without ``fix`` fixes every parameter it does not match. So ``fix='*'`` with
``estimate=('base', 'tool')`` is a registration only, and ``free='dtheta*'`` searches the joint
offsets alone. Matching is ``fnmatch.fnmatchcase`` on the names (lower case, as the models name
them; the patterns are lower-cased). Problem.free is the resulting mask: every identifier,
the identifiability report and the uncertainty see only the free parameters (docs/models.md).
"""

from __future__ import annotations

from fnmatch import fnmatchcase
from typing import Sequence

import numpy as np

from calsim.files.exceptions import InputError


def parse_patterns(patterns, option: str = "--fix") -> tuple[str, ...]:
    """'a*,b' or ['a*', 'b'] -> ('a*', 'b'); None -> (). An empty pattern is an InputError."""
    if patterns is None:
        return ()
    items = patterns.split(",") if isinstance(patterns, str) else list(patterns)
    out = tuple(str(p).strip().lower() for p in items)
    if not out or not all(out):
        raise InputError(f"{option} must be comma-separated glob patterns over parameter names, e.g. 'dalpha*,dd6', got {patterns!r}")
    return out


def free_mask(names: Sequence[str], n_frame_params: int, fix=None, free=None) -> np.ndarray:
    """(P_model + n_frame_params,) bool: which parameters an identifier may change.

    names: the model's parameter names (the frame blocks follow them, always free). A pattern
    matching no name, or a choice that leaves nothing to identify, is an InputError.
    """
    fix_p, free_p = parse_patterns(fix, "--fix"), parse_patterns(free, "--free")
    names = [str(n) for n in names]
    for option, patterns in (("--fix", fix_p), ("--free", free_p)):
        for p in patterns:
            if not any(fnmatchcase(n, p) for n in names):
                raise InputError(f"{option} pattern {p!r} matches no parameter of the model; its parameters are {', '.join(names)}")
    matches = lambda patterns: np.array([any(fnmatchcase(n, p) for p in patterns) for n in names], dtype=bool)
    if not fix_p and not free_p:
        model = np.ones(len(names), bool)
    elif not fix_p:
        model = matches(free_p)
    else:
        model = ~matches(fix_p) | matches(free_p)
    if not model.any() and not n_frame_params:
        raise InputError("--fix / --free hold every parameter of the model and no frame block is estimated: nothing to identify "
                         "(free some parameters, or add --estimate base,tool for a registration only)")
    return np.concatenate([model, np.ones(n_frame_params, bool)])


def describe(names: Sequence[str], mask: np.ndarray, fix=None, free=None) -> dict:
    """JSON-ready record of the choice for result.json: the patterns and the names held fixed."""
    return {
        "fix": list(parse_patterns(fix, "--fix")),
        "free": list(parse_patterns(free, "--free")),
        "fixed": [n for n, f in zip(names, mask) if not f],
    }
