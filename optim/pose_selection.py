"""Optimal pose selection: pick k poses from a candidate pool that identify the model best.

Input: the identification Jacobian of every candidate pose, (M, 3, P) mm per unit of
parameter (the nominal geometry is enough: the criteria are about the pose geometry). Pose c
contributes the block G_c (3, L) of the column-scaled Jacobian restricted to the identifiable
basis of the pool, and a set S the information matrix F_S = sum_{c in S} G_c^T G_c (L, L).

Scaling and basis are fixed on the whole pool, not on the set being built, so that every
criterion is one fixed function of the set: each column is divided by its RMS over the pool
(optim/identifiability.py's scaling, "one unit moves the target 1 mm RMS over the workspace"),
and the basis is the pool's identifiable basis (pivoted QR). A pose set cannot identify more
than its pool does; what the pool cannot identify is reported, not optimised.

Criteria (all maximised; s_i = sqrt(eig F_S), L of them, m = 3k rows):
  d   log det F_S                                   D-optimality (Kiefer & Wolfowitz 1960)
  o1  (prod s_i)^(1/L) / sqrt(m)                    Borm & Menq 1991
  o3  s_L, the smallest singular value               Nahvi, Hollerbach & Hayward 1994
  o4  s_L^2 / s_1, the noise amplification index     Nahvi & Hollerbach 1996
  i   -mean over the pool of tr(G_c F_S^-1 G_c^T)    I-optimality: the average prediction
                                                    variance over the pool, i.e. the expected
                                                    held-out error the validation measures
At a fixed k, O1 is a monotone function of det F_S, so ``o1`` and ``d`` choose the same poses;
both names are accepted because both are used in the literature.

Algorithm: greedy construction, then point exchange.
 1. Greedy D-optimal construction (the sequential design of Wynn 1970): start from the ridge
    eps * I (eps = RIDGE; a pose gives 3 rows, so the first L/3 poses cannot make F_S regular)
    and repeatedly add the candidate with the largest log det(I_3 + G_c F^-1 G_c^T), the
    determinant gain by the matrix determinant lemma. Used for every criterion: o3 and o4 are
    zero until the set has full rank and would give the greedy nothing to choose by.
 2. Fedorov exchange (Fedorov 1972; in the modified form of Cook & Nachtsheim 1980, which
    DETMAX, Mitchell 1974, also belongs to): for each selected pose in turn, find the candidate
    outside the set whose swap in improves the criterion most, and swap if the improvement
    exceeds the relative tolerance. Passes repeat until one makes no swap, or MAX_PASSES.
    d / o1 and i use rank-3 updates (determinant lemma, Woodbury identity); o3 / o4 evaluate
    the eigenvalues of all M candidate matrices in one batched call.
Everything is deterministic: ties go to the lowest candidate index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.robot import Robot

from .defaults import POSE_CRITERIA
from .frames import FrameModel

from .identifiability import identifiable_quantities

MAX_PAIRS = 5_000_000  # selected x candidate poses: the greedy start and each exchange pass cost one step per pair
PAIRS_WHY = ("the greedy start and every exchange pass weigh each selected pose against every candidate, about 10 s "
             "of one core per million pairs, so larger requests would run for many minutes")
RIDGE = 1e-6  # per-pose information of a scaled column averages 1, so this is negligible once regular
MAX_PASSES = 20
REL_TOL = 1e-9  # a swap must improve the criterion by this fraction
RITZ = 4  # eigenvectors in the Rayleigh-Ritz bound that prunes o3 / o4 exchange trials


@dataclass(frozen=True)
class Selection:
    indices: tuple[int, ...]  # selected candidates, ascending indices into the pool
    criterion: str
    value: float  # criterion of the selected set (d: log det; -inf / 0 when singular)
    greedy_value: float  # criterion after the greedy construction, before exchanges
    swaps: int  # exchanges made
    passes: int  # exchange passes run
    rank: int  # L: identifiable quantities of the pool (the basis the criterion is on)
    set_rank: int  # rank of the selected set's information matrix (L when it identifies all)
    basis: tuple[str, ...]  # names of the pool's basis parameters
    not_identifiable: tuple[str, ...]  # parameters outside the pool's basis
    indices_all: dict  # every criterion of the selected set, for comparison

    def to_dict(self) -> dict:
        return {
            "criterion": self.criterion,
            "n_selected": len(self.indices),
            "indices": list(self.indices),
            "value": _finite(self.value),
            "greedy_value": _finite(self.greedy_value),
            "swaps": self.swaps,
            "passes": self.passes,
            "pool_rank": self.rank,
            "set_rank": self.set_rank,
            "basis": list(self.basis),
            "not_identifiable": list(self.not_identifiable),
            "criteria": {k: _finite(v) for k, v in self.indices_all.items()},
        }


def _finite(v: float):
    return float(v) if math.isfinite(v) else None


def scaled_blocks(jacobian: np.ndarray, names: Sequence[str], length_mask) -> tuple[np.ndarray, np.ndarray]:
    """(M, 3, L) column-scaled Jacobian blocks on the pool's identifiable basis, and the basis indices."""
    jac = np.asarray(jacobian, dtype=float)
    if jac.ndim != 3 or jac.shape[1] != 3:
        raise ValueError(f"jacobian must be (M, 3, P), got {jac.shape}")
    basis, _ = identifiable_quantities(jac, names, length_mask)
    cols = jac[:, :, basis]
    scale = np.sqrt(np.sum(cols**2, axis=(0, 1)) / max(len(jac), 1))
    return cols / np.where(scale > 0, scale, 1.0), basis


def held_out_information(jacobian: np.ndarray, held_out: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """(L, L) mean per-pose information of the held-out poses (H, 3, P), in the candidates' (M, 3, P) scaling and basis."""
    scale = np.sqrt(np.sum(jacobian[:, :, basis] ** 2, axis=(0, 1)) / max(len(jacobian), 1))
    h = np.asarray(held_out, float)[:, :, basis] / np.where(scale > 0, scale, 1.0)
    return np.einsum("mri,mrj->ij", h, h) / max(len(h), 1)


def criteria(info: np.ndarray, n_rows: int) -> dict[str, float]:
    """Every criterion of information matrices (..., L, L); ``i`` needs the pool and is left out."""
    lam = np.clip(np.linalg.eigvalsh(info), 0.0, None)  # ascending
    with np.errstate(divide="ignore"):
        logdet = np.sum(np.log(lam), axis=-1)
    size = lam.shape[-1]
    s_min, s_max = np.sqrt(lam[..., 0]), np.sqrt(lam[..., -1])
    with np.errstate(divide="ignore", invalid="ignore"):
        o4 = np.where(s_max > 0, lam[..., 0] / s_max, 0.0)
    o1 = np.where(np.isfinite(logdet), np.exp(logdet / (2 * size)) / math.sqrt(n_rows), 0.0)
    return {"d": logdet, "o1": o1, "o3": s_min, "o4": o4}


def _value(info, criterion, n_rows, pool_info_mean=None):
    return CRITERIA[criterion].value(info, n_rows, pool_info_mean)


def _i_value(info, pool_info_mean):
    """-tr(W F^-1), W the pool-average information: minus the pool-mean prediction variance per sigma^2."""
    lam, vec = np.linalg.eigh(info)
    singular = lam[..., 0] <= 1e-12 * np.maximum(lam[..., -1], 1e-300)
    inv = np.einsum("...ij,...j,...kj->...ik", vec, 1.0 / np.where(lam > 0, lam, 1.0), vec)
    return np.where(singular, -np.inf, -np.einsum("ij,...ji->...", pool_info_mean, inv))


def _exchange_value(info, criterion, n_rows, pool_mean):
    """The criterion as the exchange compares it: with the ridge where its trials use one."""
    if CRITERIA[criterion].ridge:
        info = info + RIDGE * np.eye(info.shape[0])
    return float(_value(info, criterion, n_rows, pool_mean))


def select_poses(
    jacobian: np.ndarray,
    names: Sequence[str],
    length_mask,
    k: int,
    *,
    criterion: str = "d",
    max_passes: int = MAX_PASSES,
    held_out: np.ndarray | None = None,
) -> Selection:
    """Choose k of the M candidate poses. jacobian (M, 3, P) mm per unit; names, length_mask (P,).

    held_out: (H, 3, P) Jacobian of the poses the error is to be predicted at (criterion ``i``
    averages over them instead of over the candidates; scaled and restricted as the candidates).
    """
    if criterion not in CRITERIA:
        raise InputError(f"unknown criterion {criterion!r}; choose from {', '.join(CRITERIA)}")
    jac = np.asarray(jacobian, dtype=float)
    m = jac.shape[0]
    if not 1 <= k <= m:
        raise InputError(f"cannot select {k} poses from a pool of {m}")
    check_work(k, m)
    g, basis = scaled_blocks(jac, names, length_mask)
    size = g.shape[2]
    basis_names = tuple(names[b] for b in basis)
    others = tuple(n for j, n in enumerate(names) if j not in set(basis.tolist()))
    if size == 0:
        raise InputError("no parameter is identifiable from any pose of the candidate pool; nothing to optimise")
    if 3 * k < size:
        raise InputError(
            f"{k} poses give {3 * k} equations for the {size} quantities the pool can identify; select at least {math.ceil(size / 3)}"
        )
    blocks = np.einsum("mri,mrj->mij", g, g)  # (M, L, L) per-pose information
    pool_mean = blocks.mean(axis=0) if held_out is None else held_out_information(jac, held_out, basis)
    chosen = _greedy(g, k)
    greedy_value = float(_value(blocks[chosen].sum(0), criterion, 3 * k, pool_mean))
    chosen, swaps, passes = _exchange(g, blocks, chosen, criterion, max_passes, pool_mean)
    info = blocks[chosen].sum(0)
    final = {key: float(v) for key, v in criteria(info, 3 * k).items()}
    final["i"] = float(_i_value(info, pool_mean))
    lam = np.linalg.eigvalsh(info)
    set_rank = int(np.sum(lam > 1e-9 * max(lam[-1], 1e-300)))
    return Selection(
        indices=tuple(sorted(int(c) for c in chosen)),
        criterion=criterion,
        value=final[criterion],
        greedy_value=greedy_value,
        swaps=swaps,
        passes=passes,
        rank=size,
        set_rank=set_rank,
        basis=basis_names,
        not_identifiable=others,
        indices_all=final,
    )


def check_work(k: int, m: int, what: str = "pool") -> None:
    """InputError when choosing ``k`` of ``m`` poses exceeds MAX_PAIRS (refused before any Jacobian is built)."""
    if k * m > MAX_PAIRS:
        raise InputError(
            f"selecting {k} of {m} {what} poses is {k * m:.3g} pairs, more than {MAX_PAIRS:.0e} ({PAIRS_WHY}); "
            f"choose from at most {max(MAX_PAIRS // k, 1)} candidates, or select fewer poses"
        )


def _greedy(g: np.ndarray, k: int) -> list[int]:
    m, _, size = g.shape
    info = RIDGE * np.eye(size)
    chosen: list[int] = []
    available = np.ones(m, bool)
    for _ in range(k):
        gain = _logdet_gain(g, np.linalg.inv(info))
        gain[~available] = -np.inf
        c = int(np.argmax(gain))  # first maximum: lowest index on ties
        chosen.append(c)
        available[c] = False
        info = info + g[c].T @ g[c]
    return chosen


def _logdet_gain(g: np.ndarray, inv: np.ndarray) -> np.ndarray:
    """(M,) log det(I_3 + G_c inv G_c^T): the change of log det when pose c is added (determinant lemma)."""
    small = (g @ inv) @ g.transpose(0, 2, 1) + np.eye(3)
    sign, logdet = np.linalg.slogdet(small)
    return np.where(sign > 0, logdet, -np.inf)


def _exchange(g, blocks, chosen, criterion, max_passes, pool_mean):
    m, _, size = g.shape
    chosen = list(chosen)
    n_rows = 3 * len(chosen)
    swaps = passes = 0
    info = blocks[chosen].sum(0)
    current = _exchange_value(info, criterion, n_rows, pool_mean)
    for _ in range(max_passes):
        passes += 1
        swapped = False
        for pos in range(len(chosen)):
            rest = info - blocks[chosen[pos]]
            trial = _trial_values(g, blocks, rest, criterion, n_rows, pool_mean, current)
            trial[chosen] = -np.inf
            c = int(np.argmax(trial))
            if trial[c] > current + REL_TOL * max(abs(current), 1e-12):
                chosen[pos], info, current = c, rest + blocks[c], float(trial[c])
                swaps += 1
                swapped = True
        if not swapped:
            break
    return chosen, swaps, passes


def _trial_values(g, blocks, rest, criterion, n_rows, pool_mean, current=-np.inf):
    """(M,) criterion of rest + pose c for every candidate c (o3 / o4: -inf where it cannot beat ``current``)."""
    return CRITERIA[criterion].trials(g, blocks, rest, n_rows, pool_mean, current)


def _logdet_trials(g, rest):
    ridge = rest + RIDGE * np.eye(rest.shape[0])  # rest may be singular for small k
    return np.linalg.slogdet(ridge)[1] + _logdet_gain(g, np.linalg.inv(ridge))


def _d_trials(g, blocks, rest, n_rows, pool_mean, current):
    return _logdet_trials(g, rest)


def _o1_trials(g, blocks, rest, n_rows, pool_mean, current):
    return np.exp(_logdet_trials(g, rest) / (2 * rest.shape[0])) / math.sqrt(n_rows)


def _i_trials(g, blocks, rest, n_rows, pool_mean, current):
    inv = np.linalg.inv(rest + RIDGE * np.eye(rest.shape[0]))
    # Woodbury: (R + G^T G)^-1 = R^-1 - R^-1 G^T (I + G R^-1 G^T)^-1 G R^-1
    gi = np.einsum("mri,ij->mrj", g, inv)  # (M, 3, L)
    small = np.einsum("mri,msi->mrs", gi, g) + np.eye(3)
    wgi = np.einsum("ij,mrj->mri", pool_mean, gi)  # W R^-1 G^T, stored as (M, 3, L)
    correction = np.einsum("mrs,msi,mri->m", np.linalg.inv(small), gi, wgi)
    return -(np.trace(pool_mean @ inv) - correction)


def _spectral_trials(g, blocks, rest, criterion, n_rows, current):
    """o3 / o4 of rest + pose c, exact, evaluated only where an upper bound exceeds ``current``.

    Rayleigh-Ritz on the RITZ lowest eigenvectors V of ``rest`` bounds the smallest eigenvalue
    from above, lambda_min(R + A_c) <= lambda_min(V^T (R + A_c) V), a (RITZ x RITZ) problem per
    candidate; and lambda_max(R + A_c) >= lambda_max(R). Candidates whose bound cannot beat the
    current set are skipped: the pruning is exact, it only saves eigen-decompositions.
    """
    lam, vec = np.linalg.eigh(rest)
    low = vec[:, :RITZ]
    gv = g @ low  # (M, 3, RITZ)
    ritz = np.diag(lam[:RITZ]) + gv.transpose(0, 2, 1) @ gv
    bound = np.sqrt(np.clip(np.linalg.eigvalsh(ritz)[:, 0], 0.0, None))
    if criterion == "o4":
        bound = bound**2 / math.sqrt(max(lam[-1], 1e-300))
    out = np.full(len(g), -np.inf)
    hopeful = np.flatnonzero(bound > current)
    if hopeful.size:
        out[hopeful] = criteria(rest[None] + blocks[hopeful], n_rows)[criterion]
    return out


@dataclass(frozen=True)
class Criterion:
    """One optimality criterion: the figure of a pose set and of a set plus each candidate."""

    name: str
    summary: str
    value: Callable  # (info (L, L), n_rows, pool_mean) -> figure, larger is better
    trials: Callable  # (g, blocks, rest, n_rows, pool_mean, current) -> (M,) figure of rest + candidate
    ridge: bool  # the trials regularise a (possibly singular) rest, so the exchange compares with the ridge


def _criterion_value(key: str) -> Callable:
    return lambda info, n_rows, pool_mean: criteria(info, n_rows)[key]


def _spectral(key: str) -> Callable:
    return lambda g, blocks, rest, n_rows, pool_mean, current: _spectral_trials(g, blocks, rest, key, n_rows, current)


CRITERIA: dict[str, Criterion] = {
    c.name: c
    for c in (
        Criterion("d", "D-optimal: log det of the information matrix", _criterion_value("d"), _d_trials, True),
        Criterion("o1", "O1: (det)^(1/2L) / sqrt(3N); the same poses as d", _criterion_value("o1"), _o1_trials, True),
        Criterion("o3", "O3: smallest singular value (E-optimal)", _criterion_value("o3"), _spectral("o3"), False),
        Criterion("o4", "O4: noise amplification index, s_min^2 / s_max", _criterion_value("o4"), _spectral("o4"), False),
        Criterion("i", "I-optimal: pool-average prediction variance", lambda info, n_rows, pool_mean: _i_value(info, pool_mean), _i_trials, True),
    )
}
# the names the command line offers without importing this module (optim/defaults.py)
assert tuple(CRITERIA) == POSE_CRITERIA, "optim/defaults.POSE_CRITERIA must name CRITERIA's entries in order"


def pool_jacobian(arm: Robot, q_deg: np.ndarray, estimate: tuple[str, ...] = (), model: str | None = None) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(M, 3, P) nominal Jacobian of the model with the given frame blocks, its names and length mask.

    model: an identification model's name (optim/idmodels); None: the dh model (the seed's 4J errors).
    """
    if model is not None:
        return model_jacobian(arm, q_deg, model, estimate)
    model = FrameModel(base="base" in estimate, tool="tool" in estimate)
    jac = model.jacobian(arm, np.zeros(arm.n_params + model.n_extra), arm.q_from_file(q_deg))
    return jac, model.names(arm.n_joints), model.length_mask(arm.n_joints)


def model_jacobian(arm: Robot, q_deg: np.ndarray, model: str, estimate: tuple[str, ...] = ()) -> tuple[np.ndarray, list[str], np.ndarray]:
    """(M, 3, P) Jacobian at x = 0 of a registered identification model (with frame blocks), its names and length mask.

    Built as the identification builds it (``Problem.from_dataset`` on the poses with their nominal
    targets as measurements), so the columns are exactly those the identifier will see.
    """
    from calsim.models.dataset import Dataset

    from .problem import Problem

    q_deg = np.asarray(q_deg, float)
    meta = {"joint_units": list(arm.joint_units)} if arm.has_prismatic else {}
    nominal = Dataset(q_deg, np.zeros((len(q_deg), 3)), meta)
    probe = Problem.from_dataset(arm, nominal, model=model)
    points = probe.predict(np.zeros(probe.n_params)).reshape(-1, 3)
    problem = Problem.from_dataset(arm, Dataset(q_deg, points, meta), model=model, estimate=tuple(estimate))
    jac = np.array(problem.nominal_jacobian).reshape(len(q_deg), 3, problem.n_params)
    return jac, list(problem.names), np.asarray(problem.length_mask, bool)


def choose(
    arm: Robot, pool_deg: np.ndarray, k: int, criterion: str, estimate: tuple[str, ...] = (), model: str | None = None
) -> tuple[np.ndarray, Selection, dict]:
    """Selected poses (k, J) degrees, the selection report, and the criteria of the pool's first k poses.

    model: the identification model the poses are chosen for (None: dh, as before the option existed).
    """
    jac, names, mask = pool_jacobian(arm, pool_deg, estimate, model)
    sel = select_poses(jac, names, mask, k, criterion=criterion)
    g, _ = scaled_blocks(jac, names, mask)
    first = np.einsum("mri,mrj->ij", g[:k], g[:k])
    baseline = {key: float(v) for key, v in criteria(first, 3 * k).items()}
    return pool_deg[list(sel.indices)], sel, baseline
