"""Where the uncertainty of a calibration is evaluated: at a least-squares optimum (issue 17).

sigma^2 (J^T J)^-1 (optim/uncertainty.py) is the covariance of the least-squares estimate; it
describes the spread of an answer only where the residuals are at their least-squares minimum.
A swarm or another global method stops wherever its budget ends: there sigma is inflated by the
misfit and the intervals are centred on a point the noise did not put there (with pso-aco on the
seed's case, 5 of the 19 printed 95 % intervals excluded the truth). So for a method that does
not end at a least-squares optimum, a local least-squares polish from the method's answer gives
the point the covariance is evaluated at; the method's answer stays the result, and the gap
between the two (eq. (1) at each, the largest differences of the identifiable quantities) is
stated in the report. Least-squares methods (``lm``, ``lm-robust``) and the memetic ones (which
end with LM) are used as they are.

The polish is Gauss-Newton with step halving on the identifiable basis, the parameters ``lm``
estimates (dependent ones at zero, as ``lm`` holds them), in numpy: it reaches the optimum LM
reaches (the problem is nearly linear within a swarm's box) without importing
scipy.optimize, which ``calsim run --no-record`` does not load (tests/test_cli_startup.py).
"""

from __future__ import annotations

import numpy as np

from .local import identifiable_basis
from .problem import Problem
from .registry import get_method
from .result import Result
from .uncertainty import basis_and_quantities, quantity_unit

LEAST_SQUARES_FAMILIES = ("local", "memetic")  # registry families whose answer is a least-squares optimum
MAX_STEPS = 50  # Gauss-Newton steps; from a swarm's answer it converges in 3-6
STEP_RTOL = 1e-10  # stop when the sum of squares changes by less than this fraction (rounding: ~3e-12)


def covariance_point(problem: Problem, result: Result, method: str) -> tuple[np.ndarray, dict | None]:
    """(x (P,) to evaluate the uncertainty at, what was done or None).

    ``problem``: the problem the uncertainty is computed on (a robust method's inliers).
    The returned dict (JSON-ready) holds the polish: eq. (1) at the method's answer and at the
    polish, mm, the largest differences of the identifiable quantities (lengths mm, angles rad),
    and the residual evaluations it took.
    """
    if get_method(method).family in LEAST_SQUARES_FAMILIES:
        return result.x, None
    x_polish, evaluations = gauss_newton(problem, result.x)
    fun = float(problem.position_errors(x_polish).sum())
    if not (np.isfinite(fun) and np.all(np.isfinite(x_polish))):
        return result.x, None  # nothing better to offer; the note below is not added
    # the gap in what the data determine: the identifiable quantities (a swarm's dependent parameters
    # drift along the null space, which moves basis parameters such as dd2 but not dd2 + dd3)
    _, quantities = basis_and_quantities(problem)
    gaps = [(quantity_unit(label), abs(float(c @ (x_polish - result.x)))) for label, c in quantities]
    lengths = np.array([g for unit, g in gaps if unit == "mm"])
    angles = np.array([g for unit, g in gaps if unit == "rad"])
    fit_method = float(problem.position_errors(result.x).sum())
    info = {
        "point": "least-squares polish (Gauss-Newton) of the method's answer; the result stays the method's answer",
        "method_fitness_mm": fit_method,
        "polish_fitness_mm": fun,
        "max_length_gap_mm": float(lengths.max(initial=0.0)),
        "max_angle_gap_rad": float(angles.max(initial=0.0)),
        "polish_nfev": int(evaluations),
    }
    return x_polish, info


def gauss_newton(problem: Problem, x0: np.ndarray) -> tuple[np.ndarray, int]:
    """(x (P,) at the least-squares optimum near x0, residual evaluations used).

    Steps on the identifiable basis (``identifiable_basis``, dependent parameters at zero) with
    the column-scaled Jacobian (mm and rad columns), each step halved until the sum of squares
    does not grow; stops when it falls by less than STEP_RTOL of itself.
    """
    basis = identifiable_basis(problem)
    x = np.array(x0, dtype=float)
    x[~basis] = 0.0
    r = problem.residuals(x)
    ssr, evaluations = float(r @ r), 1
    for _ in range(MAX_STEPS):
        jac = problem.jacobian(x)[:, basis]
        scale = np.linalg.norm(jac, axis=0)
        scale = np.where(scale > 0, scale, 1.0)
        step = np.linalg.lstsq(jac / scale, -r, rcond=None)[0] / scale
        t, improved = 1.0, False
        while t >= 1e-6:
            trial = x.copy()
            trial[basis] += t * step
            r_trial = problem.residuals(trial)
            evaluations += 1
            ssr_trial = float(r_trial @ r_trial)
            if np.isfinite(ssr_trial) and ssr_trial <= ssr:
                improved = True
                break
            if np.isfinite(ssr_trial) and ssr_trial <= ssr * (1 + STEP_RTOL):
                break  # at the optimum up to rounding: no halving finds more
            t /= 2
        if not improved:
            break
        done = ssr - ssr_trial <= STEP_RTOL * ssr
        x, r, ssr = trial, r_trial, ssr_trial
        if done:
            break
    return x, evaluations


def polish_note(method: str, info: dict) -> str:
    """One line for the report: where the intervals were evaluated and how far that is from the answer."""
    method = get_method(method).name  # an identifier object (optim/registry.py, resolve_method): its recorded name
    return (
        f"intervals at the least-squares optimum, a Gauss-Newton polish of {method}'s answer (eq. (1) "
        f"{info['method_fitness_mm']:.4g} mm at the answer, {info['polish_fitness_mm']:.4g} mm at the polish; "
        f"identifiable quantities up to {info['max_length_gap_mm']:.3g} mm / {info['max_angle_gap_rad']:.3g} rad apart); "
        f"the result is {method}'s answer"
    )
