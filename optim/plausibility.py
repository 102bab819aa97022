"""Identified errors no real arm has: a warning naming the likely causes (issue 17).

A calibration corrects a nominal model by manufacturing and assembly errors: tenths of a
millimetre and hundredths of a degree (docs/world.md's realistic tolerances are 0.1 mm and
0.03 deg; the seed's Table 2, larger on purpose, reaches 0.22 mm and 1.7 deg, and its search box
is +-0.25 mm / +-2.9 deg). An identified error beyond 5 mm or 5 deg is the fit absorbing something
else: a wrong tool offset (``--tool-offset 0,0,50`` on a flange-centre target gives dd6 = -50 mm
and converges), a robot file of another arm, or positions in the wrong unit. The bounds below
are far beyond any tolerance and far below those mistakes; beyond them ``calibrate`` warns (a
warning in ``Calibration.warnings``, printed by the command line, kept in result.json).

Checked: the identified (basis) parameters of the identification model, by unit, at the
method's answer and, for a method that stops on its search box (a swarm), at the least-squares
optimum of optim/covariance_point.py too: a swarm cannot leave its box, its least-squares polish can. Estimated
base / tool frame blocks are not errors of the arm (a tracker stands metres away) and are not
checked.
"""

from __future__ import annotations

import math

import numpy as np

from .idmodels.compliance import C_BOUND
from .problem import Problem

PLAUSIBLE = {  # unit -> largest plausible identified error
    "mm": 5.0,  # lengths
    "rad": math.radians(5.0),  # angles: 5 deg, above the seed's Table 2 (1.7 deg) and its box (2.9 deg)
    "urad/(N m)": C_BOUND,  # compliance: softer than 5e3 N m/rad is no industrial joint
}
CAUSES = (
    "a wrong tool offset (--tool-offset, the sidecar's tool_offset_mm), a robot file of another arm "
    "(--robot), or positions in another unit (--units)"
)


def plausibility_warnings(problem: Problem, x: np.ndarray, identified: list[str], where: str = "") -> list[str]:
    """One warning listing the identified model parameters beyond PLAUSIBLE, largest first; [] if none.

    ``where``: words placed after "identified error(s)", naming the point checked if not the answer.
    """
    names, units = list(problem.model.names), list(problem.model.units)
    wanted = set(identified)
    beyond = []
    for k, (name, unit) in enumerate(zip(names, units)):
        limit = PLAUSIBLE.get(unit)
        if name in wanted and limit is not None and abs(x[k]) > limit:
            beyond.append((abs(x[k]) / limit, name, float(x[k]), unit))
    if not beyond:
        return []
    beyond.sort(reverse=True)
    shown = ", ".join(f"{n} = {_fmt(v, u)}" for _, n, v, u in beyond[:6]) + (", ..." if len(beyond) > 6 else "")
    return [
        f"{len(beyond)} identified error(s){where} beyond what a real arm has ({shown}; plausible: lengths within "
        f"{PLAUSIBLE['mm']:g} mm, angles within {math.degrees(PLAUSIBLE['rad']):g} deg): the fit is absorbing something else, likely {CAUSES}"
    ]


def _fmt(value: float, unit: str) -> str:
    if unit == "rad":
        return f"{math.degrees(value):.3g} deg"
    return f"{value:.4g} {unit}"
