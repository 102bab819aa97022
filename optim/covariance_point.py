"""Where the uncertainty of a calibration is evaluated: at a least-squares optimum (issue 17).

sigma^2 (J^T J)^-1 (optim/uncertainty.py) is the covariance of the least-squares estimate; it
describes the spread of an answer only where the residuals are at their least-squares minimum.
A swarm or another global method stops wherever its budget ends: there sigma is inflated by the
misfit and the intervals are centred on a point the noise did not put there (with pso-aco on the
seed's case, 5 of the 19 printed 95 % intervals excluded the truth). So for a method that does
not end at a least-squares optimum, an LM polish from the method's answer gives the point the
covariance is evaluated at; the method's answer stays the result, and the gap between the two
(eq. (1) at each, the largest parameter differences) is stated in the report. Least-squares
methods (``lm``, ``lm-robust``) and the memetic ones (which end with LM) are used as they are.
"""

from __future__ import annotations

import numpy as np

from .local import LevenbergMarquardt
from .problem import Problem
from .registry import get_method
from .result import Result
from .uncertainty import basis_and_quantities, quantity_unit

LEAST_SQUARES_FAMILIES = ("local", "memetic")  # registry families whose answer is a least-squares optimum
POLISH = LevenbergMarquardt()


def covariance_point(problem: Problem, result: Result, method: str) -> tuple[np.ndarray, dict | None]:
    """(x (P,) to evaluate the uncertainty at, what was done or None).

    ``problem``: the problem the uncertainty is computed on (a robust method's inliers).
    The returned dict (JSON-ready) holds the polish: eq. (1) at the method's answer and at the
    polish, mm, the largest differences of the identifiable quantities (lengths mm, angles rad),
    and the LM evaluations it took.
    """
    if get_method(method).family in LEAST_SQUARES_FAMILIES:
        return result.x, None
    polish = POLISH.solve(problem, x0=result.x, method="lm")
    if not (np.isfinite(polish.fun) and np.all(np.isfinite(polish.x))):
        return result.x, None  # nothing better to offer; the note below is not added
    # the gap in what the data determine: the identifiable quantities (a swarm's dependent parameters
    # drift along the null space, which moves basis parameters such as dd2 but not dd2 + dd3)
    _, quantities = basis_and_quantities(problem)
    gaps = [(quantity_unit(label), abs(float(c @ (polish.x - result.x)))) for label, c in quantities]
    lengths = np.array([g for unit, g in gaps if unit == "mm"])
    angles = np.array([g for unit, g in gaps if unit == "rad"])
    fit_method = float(problem.position_errors(result.x).sum())
    info = {
        "point": "lm polish of the method's answer (the result stays the method's answer)",
        "method_fitness_mm": fit_method,
        "polish_fitness_mm": float(polish.fun),
        "max_length_gap_mm": float(lengths.max(initial=0.0)),
        "max_angle_gap_rad": float(angles.max(initial=0.0)),
        "polish_nfev": int(polish.nfev),
    }
    return polish.x, info


def polish_note(method: str, info: dict) -> str:
    """One line for the report: where the intervals were evaluated and how far that is from the answer."""
    return (
        f"intervals at the least-squares optimum, an LM polish of {method}'s answer (eq. (1) "
        f"{info['method_fitness_mm']:.4g} mm at the answer, {info['polish_fitness_mm']:.4g} mm at the polish; "
        f"identifiable quantities up to {info['max_length_gap_mm']:.3g} mm / {info['max_angle_gap_rad']:.3g} rad apart); "
        f"the result is {method}'s answer"
    )
