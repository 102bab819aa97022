"""Identified errors no real arm has: a warning naming the likely causes (issue 17).

A calibration corrects a nominal model by manufacturing and assembly errors: tenths of a
millimetre and hundredths of a degree (docs/world.md's realistic tolerances are 0.1 mm and
0.03 deg; the seed's Table 2, larger on purpose, reaches 0.22 mm and 1.7 deg, and its search box
is +-0.25 mm / +-2.9 deg). An identified error beyond 5 mm or 5 deg is the fit absorbing something
else: a wrong tool offset (``--tool-offset 0,0,50`` on a flange-centre target gives dd6 = -50 mm
and converges), a robot file of another arm, or positions in the wrong unit. The bounds below
are far beyond any tolerance and far below those mistakes; beyond them ``calibrate`` warns (a
warning in ``Calibration.warnings``, printed by the command line, kept in result.json).

Before blaming units, a large value whose effect on the points is a frame's is named as that
frame's: a constant shift of every point is where the base stands (its height when along the base
z axis: a torso or first-joint dd absorbing the base height), a shift fixed in the flange is the
tool offset (its length when along the flange z axis). Compliances beyond their bound get their
own warning, in compliance terms (a wrist joint carries little gravity torque, so its compliance
is the least determined).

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


FRAME_SHARE = 0.9  # a parameter's Jacobian column this much (squared-norm fraction) inside a frame's directions belongs to that frame
COMPLIANCE_CAUSES = (
    "a joint that carries little gravity torque (a wrist) has a poorly determined compliance (see its interval), or the "
    "assumed masses / payload are wrong (--payload-kg, --mass-scale, the robot file's mass_kg)"
)


def plausibility_warnings(problem: Problem, x: np.ndarray, identified: list[str], where: str = "") -> list[str]:
    """Warnings listing the identified model parameters beyond PLAUSIBLE, largest first; [] if none.

    Lengths and angles: one warning. A value whose effect on the measured points is a frame's
    (a constant shift of every point: the base position, its height when along the base z axis;
    a shift fixed in the flange: the tool offset, its length when along the flange z axis) is
    named as that frame's before the generic causes (units, robot file). Compliances: their own
    warning, in compliance terms. ``where``: words placed after "identified error(s)", naming the
    point checked if not the answer. ``x``: (P,) the parameter vector checked.
    """
    names, units = list(problem.model.names), list(problem.model.units)
    wanted = set(identified)
    beyond = []
    for k, (name, unit) in enumerate(zip(names, units)):
        limit = PLAUSIBLE.get(unit)
        if name in wanted and limit is not None and abs(x[k]) > limit:
            beyond.append((abs(x[k]) / limit, k, name, float(x[k]), unit))
    if not beyond:
        return []
    beyond.sort(reverse=True)
    out = []
    geometric = [b for b in beyond if b[4] != "urad/(N m)"]
    soft = [b for b in beyond if b[4] == "urad/(N m)"]
    if geometric:
        shown = ", ".join(f"{n} = {_fmt(v, u)}" for _, _, n, v, u in geometric[:6]) + (", ..." if len(geometric) > 6 else "")
        kinds = {u for *_, u in geometric}
        plausible = " and ".join(
            part for unit, part in (("mm", f"lengths within {PLAUSIBLE['mm']:g} mm"), ("rad", f"angles within {math.degrees(PLAUSIBLE['rad']):g} deg"))
            if unit in kinds
        )
        owners = frame_owners(problem, x, [k for _, k, *_ in geometric])
        named = [f"{names[k]} is {what}" for k, (what, _) in owners.items()]
        rest = [n for _, k, n, *_ in geometric if k not in owners]
        frames = {frame for _, frame in owners.values()}
        said = ""
        if named:
            estimated = frames <= set(problem.frames.estimated)
            likely = {"base": "a base placement the robot file does not give (its base table; or --estimate base)",
                      "tool": "a wrong tool offset (--tool-offset, the sidecar's tool_offset_mm; or --estimate tool)"}
            said = "; ".join(named) + " (its effect on the points is that frame's): " + (
                "the estimated frame takes the same directions, so the value is the frame's, not an error of the arm"
                if estimated else "likely " + " or ".join(likely[f] for f in sorted(frames))
            )
        if rest:
            said += ("; " if said else "") + (f"{', '.join(rest)}: " if named else "") + f"the fit is absorbing something else, likely {CAUSES}"
        out.append(f"{len(geometric)} identified error(s){where} beyond what a real arm has ({shown}; plausible: {plausible}): {said}")
    if soft:
        shown = ", ".join(f"{n} = {v:.4g} {u}" for _, _, n, v, u in soft[:6]) + (", ..." if len(soft) > 6 else "")
        out.append(
            f"{len(soft)} identified compliance(s){where} softer than any industrial joint ({shown}; plausible: up to "
            f"{PLAUSIBLE['urad/(N m)']:g} urad/(N m), a stiffness of {1e6 / PLAUSIBLE['urad/(N m)']:.3g} N m/rad): likely {COMPLIANCE_CAUSES}"
        )
    return out


def frame_owners(problem: Problem, x: np.ndarray, columns: list[int]) -> dict[int, tuple[str, str]]:
    """{parameter index: (what it acts as, "the base height", "the tool length", ...; "base" / "tool")} for those of ``columns``
    whose Jacobian column at x (P,) lies (FRAME_SHARE) in the base-translation or the tool-offset directions."""
    n = problem.n_poses
    jac = problem.position_jacobian(x).reshape(3 * n, -1)[:, columns]  # (3N, C), mm per unit (positions only, also for full-pose rows)
    rot = problem.frames.placement(problem.model, x)[0] if problem.frames.n_extra else np.eye(3)  # measurement <- robot base
    shift = np.tile(np.eye(3), (n, 1))  # every point alike
    found = {}
    flange = problem.arm_frames(x)[:, -1, :3, :3]  # (N, 3, 3) DH frame J in the robot base frame
    tool = np.einsum("ij,njk->nik", rot, flange).reshape(3 * n, 3)  # a shift fixed in the flange, in the measurement frame
    for c, k in enumerate(columns):
        col = jac[:, c]
        energy = float(col @ col)
        if energy <= 0:
            continue
        for kind, dirs in (("base", shift), ("tool", tool)):
            coef, *_ = np.linalg.lstsq(dirs, col, rcond=None)
            resid = col - dirs @ coef
            if 1.0 - float(resid @ resid) / energy >= FRAME_SHARE:
                axis = rot.T @ coef if kind == "base" else coef  # base: robot base axes; tool: flange (DH frame J) axes
                along_z = abs(axis[2]) >= 0.9 * np.linalg.norm(axis)
                found[k] = ({"base": ("the base height" if along_z else "the base position"),
                             "tool": ("the tool length" if along_z else "the tool offset")}[kind], kind)
                break
    return found


def _fmt(value: float, unit: str) -> str:
    if unit == "rad":
        return f"{math.degrees(value):.3g} deg"
    return f"{value:.4g} {unit}"
