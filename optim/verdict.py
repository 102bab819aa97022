"""One verdict per calibration: did the fit reach its noise, and if not, why and what to try (issue 26).

Three facts decide it, each measured elsewhere:

- the misfit test (optim/misfit.py): sigma-hat / sigma and p at the weighted least-squares fit,
  and sigma-hat / sigma at the method's own answer;
- where the answer stands against the least-squares optimum: the Gauss-Newton polish of
  optim/covariance_point.py (eq. (1) at the answer and at the polish) for a method that does not
  end at a least-squares optimum, and the misfit test's residual at the answer for any method;
- the parameters a bounded search left on its walls (optim/calibration.py, ``on_bounds``).

Precedence: an identifier that stopped short of the least-squares minimum (or on its box) is
reported first, since its figures are not the model's; the misfit at the minimum, if any, is
said in the same line. Otherwise the fit either explains the data within the stated noise, or
does not (the richer models to try follow optim/idmodels' order of richness), or was not tested
(no noise stated). The line never states a fit and contradicts it after: it is the one
conclusion; the warnings above it give the details.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from scipy.special import chdtr  # chi-square lower tail (misfit.py imports scipy.special already)

SHORT_RATIO = 1.1  # the answer's eq. (1) this much above the least-squares optimum's: stopped short
SHORT_MM_PER_POSE = 1e-3  # ... and by more than this per pose (rounding and noise-free data: no verdict on 1e-9 mm)
LOW_P = 0.01  # lower-tail p below this: the residual is well below the stated noise


class VerdictKind(enum.Enum):
    FITS_NOISE = "fits-noise"  # residual within the stated noise
    MISFIT = "misfit"  # residual beyond the stated noise at the least-squares minimum: the model misses part of the arm
    STOPPED_SHORT = "stopped-short"  # the identifier ended away from the least-squares minimum (or on its search box)
    UNTESTED = "untested"  # no noise stated (or noise-free data): the fit cannot be compared with its noise


@dataclass(frozen=True)
class Verdict:
    kind: VerdictKind
    line: str  # the console line, "verdict: ..."
    advice: str | None = None  # what to try, None when nothing is needed
    sigma_ratio: float | None = None  # sigma-hat / sigma at the least-squares fit
    p_value: float | None = None  # misfit test p (upper tail)
    answer_fitness_mm: float | None = None  # eq. (1) at the method's answer, when compared with the optimum
    optimum_fitness_mm: float | None = None  # eq. (1) at the least-squares optimum near it
    on_bounds: tuple[str, ...] = ()  # parameters the search left on its box

    @property
    def ok(self) -> bool:
        return self.kind is VerdictKind.FITS_NOISE

    def to_dict(self) -> dict:
        return {
            "kind": self.kind.value, "line": self.line, "advice": self.advice, "sigma_ratio": self.sigma_ratio,
            "p_value": self.p_value, "answer_fitness_mm": self.answer_fitness_mm, "optimum_fitness_mm": self.optimum_fitness_mm,
            "on_bounds": list(self.on_bounds),
        }


def judge(
    misfit: dict | None, *, method: str, least_squares: bool, n_poses: int, polish: dict | None = None,
    on_bounds: tuple[str, ...] = (), suggestion: str = "", implausible: bool = False, regularised: bool = False,
) -> Verdict:
    """The verdict of one calibration.

    ``misfit``: the record's misfit block (optim/misfit.py ``Misfit.to_dict()``), or None;
    ``least_squares``: the method ends at a least-squares optimum (lm, memetic); ``n_poses``:
    measured points (rows); ``polish``: optim/covariance_point.py's dict (eq. (1) at the answer and
    at the polish, mm) or None; ``on_bounds``: names of parameters on the search box;
    ``suggestion``: the models to try after a misfit (optim/misfit.py suggest_models; "" when none
    is richer); ``implausible``: a plausibility warning was raised (optim/plausibility.py);
    ``regularised``: a ridge fit, away from the plain least-squares minimum on purpose.
    """
    m = misfit or {}
    tested = bool(m.get("tested")) and m.get("p_value") is not None and m.get("sigma_ratio") is not None
    ratio, p = (m.get("sigma_ratio"), m.get("p_value")) if tested else (None, None)
    flagged = tested and p < m.get("threshold", 0.01)
    at_answer = m.get("sigma_ratio_at_estimate") if tested else None
    answer_fun = optimum_fun = None
    short_reasons = []
    if polish is not None:
        answer_fun, optimum_fun = float(polish["method_fitness_mm"]), float(polish["polish_fitness_mm"])
        if answer_fun > SHORT_RATIO * optimum_fun and answer_fun - optimum_fun > SHORT_MM_PER_POSE * n_poses:
            short_reasons.append(f"eq. (1) {answer_fun:.4g} mm at its answer, {optimum_fun:.4g} mm at the least-squares optimum")
    # compared with where an unweighted least-squares fit of these rows ends (the tracker model weighs rows unequally, so
    # that is above the weighted minimum without the identifier stopping short), whitened alike (optim/misfit.py)
    own = (m.get("sigma_ratio_at_unweighted_minimum") or ratio) if tested else None  # >= ratio; files before it: ratio
    if tested and not regularised and at_answer is not None and at_answer > SHORT_RATIO * own and at_answer > 1.0 and not short_reasons:
        short_reasons.append(f"its residual {at_answer:.3g}x the stated noise, {own:.3g}x at the least-squares minimum")
    if on_bounds:
        short_reasons.append(f"{len(on_bounds)} parameter(s) on the search bounds")
    figures = dict(sigma_ratio=ratio, p_value=p, answer_fitness_mm=answer_fun, optimum_fitness_mm=optimum_fun, on_bounds=tuple(on_bounds))
    noise = f"residual {ratio:.3g}x the stated noise ({m.get('noise_source')}, p = {p:.2g} on {m.get('dof')} dof)" if tested else ""
    if short_reasons:
        if least_squares:
            advice = "check the data for gross errors (--robust) and the robot file; the least-squares iterations ended early"
        else:
            advice = "use --method lm (the least-squares minimum" + (", or widen --bound-mm / --bound-rad)" if on_bounds else ")")
        tail = f"; even at the minimum the model does not explain the data: {noise}" if flagged else ""
        line = f"verdict: {method} stopped short of the least-squares minimum ({'; '.join(short_reasons)}){tail}: {advice}"
        return Verdict(VerdictKind.STOPPED_SHORT, line, advice, **figures)
    if flagged:
        advice = f"try {suggestion}" if suggestion else "no registered model is richer: the residual holds effects no model contains"
        line = f"verdict: misfit, the model does not explain the data: {noise}; {advice}"
        return Verdict(VerdictKind.MISFIT, line, advice, **figures)
    if tested:
        extra = ""
        if m.get("chi2") is not None and chdtr(m["dof"], m["chi2"]) < LOW_P:  # lower tail
            extra = "; the residual is well below it: the stated noise is larger than the data's (intervals too wide)"
        if implausible:
            extra += "; but identified values no real arm has are absorbing something (the warning above)"
        return Verdict(VerdictKind.FITS_NOISE, f"verdict: fits its noise, {noise}{extra}", None, **figures)
    why = "; ".join(m.get("notes", ())) or "no misfit test"
    advice = "give --noise-mm S (the tracker's sigma per axis, mm) or a --sigma-column to test the fit"
    odd = "; identified values no real arm has are absorbing something (the warning above)" if implausible else ""
    return Verdict(VerdictKind.UNTESTED, f"verdict: not tested against its noise ({why}){odd}", advice, **figures)
