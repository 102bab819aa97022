"""Plan a campaign for a target accuracy: the fewest poses whose predicted held-out error is at most E.

Inputs are Jacobians only (core optim sees no simulator): the identification model's nominal
Jacobian at the candidate poses the tracker can see, (M, 3, P) mm per unit, and at the
workspace poses the accuracy is judged on, (H, 3, P). The caller decides which candidates are
visible (sim/visibility.py) and passes only those.

Prediction (optim/uncertainty.py): with isotropic noise sigma per coordinate, a set S identifies
the pool's basis parameters with covariance sigma^2 (J_S,B^T J_S,B)^-1, and the predicted
held-out error is ``Uncertainty.predict`` on the workspace Jacobian with no held-out noise: the
mean over the workspace poses of the position error of the calibrated model against the arm's
true positions, averaged over the parameter error (the figure ``validation.truth`` reports in a
simulation). Bias (model mismatch) is outside it, as there.

Search: for a size n the set is the I-optimal one (optim/pose_selection.py, criterion ``i``
averaged over the workspace poses, greedy start + Fedorov exchange); the predicted error falls
with n, so the smallest n that reaches E is found by growing n by half until it does and then
bisecting. If all the candidates together do not reach E, E is unreachable from the pool and
the plan says with what figure.

Measuring order: the chosen set is ordered so that every prefix is as good as the set allows:
D-optimal steps (largest log det gain) while the prefix cannot yet identify every quantity,
then I-optimal steps (smallest workspace-average prediction variance). The curve is the
predicted error after each pose, None while the prefix identifies fewer quantities than the pool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from calsim.files.exceptions import InputError

from .pose_selection import RIDGE, held_out_information, scaled_blocks, select_poses
from .uncertainty import Uncertainty

CRITERION = "i"  # the selection criterion of every plan: the workspace-average prediction variance
RANK_RTOL = 1e-9  # relative eigenvalue below which a prefix's information is rank-deficient (as optim/pose_selection.py)
GROWTH = 1.5  # factor by which the search grows n until the target is reached
FIGURES = ("mean", "p95")  # what must be <= E: the expected held-out mean, or its 95th percentile over campaigns (one campaign's spread)


@dataclass(frozen=True)
class Plan:
    """A planned campaign: which candidates in which order, and what they are predicted to reach."""

    order: tuple[int, ...]  # candidate indices (into the visible candidates) in measuring order
    curve: tuple[float | None, ...]  # predicted held-out mean error after each pose, mm (None: not yet identifying)
    target_mm: float  # E, the held-out mean error asked for
    noise_mm: float  # sigma per coordinate the prediction assumes
    searched: dict  # n -> the figure held to the target for the I-optimal n-set, mm (None: singular), every size the search tried
    rank: int  # L, quantities the candidates identify (the prediction's basis)
    basis: tuple[str, ...]  # the basis parameters
    not_identifiable: tuple[str, ...]  # parameters the candidates cannot identify (left at nominal)
    range_5_95_mm: tuple[float, float] | None = None  # 5-95 % range of the plan's held-out mean over parameter errors (one campaign's spread)
    figure: str = "mean"  # which figure the search held to the target (FIGURES)

    @property
    def n(self) -> int:
        return len(self.order)

    @property
    def predicted_mm(self) -> float | None:
        return self.curve[-1] if self.curve else None

    def to_dict(self) -> dict:
        return {
            "criterion": CRITERION,
            "figure": self.figure,
            "target_mm": self.target_mm,
            "noise_mm": self.noise_mm,
            "n_poses": self.n,
            "predicted_mm": self.predicted_mm,
            "predicted_mm_5_95": None if self.range_5_95_mm is None else list(self.range_5_95_mm),
            "curve": [{"n": k + 1, "predicted_mm": v} for k, v in enumerate(self.curve)],
            "searched": {str(k): v for k, v in sorted(self.searched.items())},
            "rank": self.rank,
            "basis": list(self.basis),
            "not_identifiable": list(self.not_identifiable),
        }


class Unreachable(InputError):
    """The target is below what every candidate together is predicted to reach."""

    def __init__(self, target_mm: float, best_mm: float | None, n_candidates: int):
        self.best_mm = best_mm
        best = "no figure (the candidates do not identify the model)" if best_mm is None else f"{best_mm:.4g} mm"
        super().__init__(f"target {target_mm:g} mm cannot be reached from the {n_candidates} visible candidates: "
                         f"all of them together are predicted to reach {best}; raise --target-mm, lower the noise or widen the pool")


def predicted_error(jacobian: np.ndarray, workspace: np.ndarray, basis: np.ndarray, noise_mm: float) -> float | None:
    """Predicted held-out mean error (against the true positions), mm, of a set with Jacobian (n, 3, P) on the basis (P,) bool.

    workspace: (H, 3, P) Jacobian at the poses the error is averaged over. None if the set does
    not identify every basis quantity.
    """
    figures = prediction(jacobian, workspace, basis, noise_mm)
    return None if figures is None else figures["mean_mm"]


def prediction(jacobian: np.ndarray, workspace: np.ndarray, basis: np.ndarray, noise_mm: float) -> dict | None:
    """``Uncertainty.predict``'s figures (mean_mm, rms_mm, max_mm, mean_mm_5_95) for the set, as ``predicted_error``; None if singular."""
    jac_b = np.asarray(jacobian, float)[:, :, basis].reshape(-1, int(basis.sum()))
    scale = np.linalg.norm(jac_b, axis=0)
    if jac_b.shape[0] < jac_b.shape[1] or not np.all(scale > 0):
        return None
    _, s, vt = np.linalg.svd(jac_b / scale, full_matrices=False)
    if s[-1] <= RANK_RTOL * s[0]:
        return None
    cov = noise_mm**2 * ((vt.T / s**2) @ vt) / np.outer(scale, scale)
    names = tuple(str(i) for i in np.flatnonzero(basis))
    n_rows = jac_b.shape[0]
    unc = Uncertainty(names, basis, np.zeros(basis.size), cov, float(noise_mm), False, n_rows - len(names), n_rows, ())
    return unc.predict(workspace, noise_mm=0.0)


def plan_poses(
    candidates: np.ndarray,
    workspace: np.ndarray,
    names: Sequence[str],
    length_mask,
    *,
    noise_mm: float,
    target_mm: float,
    figure: str = "mean",
) -> Plan:
    """The fewest visible candidates (M, 3, P) whose predicted workspace (H, 3, P) mean error is <= target_mm.

    figure: "mean" holds the expected held-out mean error to the target; "p95" its 95th
    percentile over campaigns (the noise of one campaign moves the result about the mean).

    Raises ``Unreachable`` (an InputError) when all M candidates together stay above the target.
    """
    cand = np.asarray(candidates, float)
    work = np.asarray(workspace, float)
    if len(cand) == 0:
        raise InputError("no candidate pose is left to plan with (the pool is empty or the tracker sees none of it)")
    if not (noise_mm > 0 and math.isfinite(noise_mm)):
        raise InputError(f"--noise-mm must be above 0 (the plan is about averaging noise), got {noise_mm:g}")
    if not (target_mm > 0 and math.isfinite(target_mm)):
        raise InputError(f"--target-mm must be above 0, got {target_mm:g}")
    if figure not in FIGURES:
        raise InputError(f"unknown figure {figure!r}; choose from {', '.join(FIGURES)}")
    g, basis_idx = scaled_blocks(cand, names, length_mask)
    size = g.shape[2]
    if size == 0:
        raise InputError("no parameter is identifiable from the visible candidates; nothing to plan")
    basis = np.zeros(cand.shape[2], bool)
    basis[basis_idx] = True
    m = len(cand)
    searched: dict[int, float | None] = {}

    def error_of(n: int) -> tuple[float, tuple[int, ...]]:
        chosen = tuple(range(m)) if n == m else select_poses(cand, names, length_mask, n, criterion=CRITERION, held_out=work).indices
        figures = prediction(cand[list(chosen)], work, basis, noise_mm)
        value = None if figures is None else (figures["mean_mm"] if figure == "mean" else figures["mean_mm_5_95"][1])
        searched[n] = value
        return (math.inf if value is None else value), chosen

    n_low = max(1, math.ceil(size / 3))
    if n_low > m:
        raise Unreachable(target_mm, None, m)
    failing, n = n_low - 1, n_low
    value, chosen = error_of(n)
    while value > target_mm:
        if n == m:
            raise Unreachable(target_mm, None if math.isinf(value) else value, m)
        failing, n = n, min(m, max(n + 1, math.ceil(GROWTH * n)))
        value, chosen = error_of(n)
    while n - failing > 1:  # bisect: failing misses the target, n reaches it
        middle = (failing + n) // 2
        v, c = error_of(middle)
        if v <= target_mm:
            n, value, chosen = middle, v, c
        else:
            failing = middle
    order = measuring_order(g[list(chosen)], held_out_information(cand, work, basis_idx))
    ordered = [chosen[i] for i in order]
    curve = tuple(predicted_error(cand[ordered[: k + 1]], work, basis, noise_mm) for k in range(len(ordered)))
    final = prediction(cand[ordered], work, basis, noise_mm)
    return Plan(
        order=tuple(int(c) for c in ordered),
        curve=curve,
        target_mm=float(target_mm),
        noise_mm=float(noise_mm),
        searched=searched,
        rank=size,
        basis=tuple(names[b] for b in basis_idx),
        not_identifiable=tuple(n for j, n in enumerate(names) if not basis[j]),
        range_5_95_mm=None if final is None else tuple(final["mean_mm_5_95"]),
        figure=figure,
    )


def measuring_order(g: np.ndarray, weight: np.ndarray) -> list[int]:
    """Order of the n poses with scaled blocks g (n, 3, L): D-optimal steps while rank-deficient, then I-optimal ones.

    weight: (L, L) the workspace-average information the I-steps average the prediction variance with.
    Ties go to the lowest index, so the order is deterministic.
    """
    n, _, size = g.shape
    blocks = np.einsum("mri,mrj->mij", g, g)
    info = np.zeros((size, size))
    left = list(range(n))
    order: list[int] = []
    while left:
        trial = info[None] + blocks[left]  # (R, L, L)
        lam = np.linalg.eigvalsh(info)
        if lam[0] <= RANK_RTOL * max(lam[-1], 1e-300):
            score = np.linalg.slogdet(trial + RIDGE * np.eye(size))[1]
        else:
            score = -np.einsum("ij,rji->r", weight, np.linalg.inv(trial))
        pick = left[int(np.argmax(score))]
        order.append(pick)
        left.remove(pick)
        info = info + blocks[pick]
    return order
