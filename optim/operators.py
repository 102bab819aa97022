"""Named pieces a swarm identifier is composed of (see swarm.py).

Each operator is a small frozen dataclass, so its repr names the variant and goes into
result.json. Where the seed paper leaves a detail open, the field that decides it says so;
docs/paper-to-implementation.md lists every such decision.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

# ---------------------------------------------------------------- inertia schedules (iteration -> w)


@dataclass(frozen=True)
class ConstantInertia:
    w: float = 0.729  # Clerc-Kennedy constriction value, the usual partner of c1 = c2 = 1.49

    def __call__(self, t: int, t_max: int) -> float:
        return self.w


@dataclass(frozen=True)
class LinearInertia:
    """Seed eq. (4): w = w_max - T / T_max (w_max - w_min), Shi & Eberhart.

    Decision: T runs over 0..T_max with T_max = iterations - 1, so the first iteration uses
    w_max and the last exactly w_min.
    """

    w_max: float = 0.8
    w_min: float = 0.4

    def __call__(self, t: int, t_max: int) -> float:
        return self.w_max - (t / max(t_max, 1)) * (self.w_max - self.w_min)


# ---------------------------------------------------------------- pheromone


@dataclass(frozen=True)
class PheromoneTrail:
    """The pheromone intensity tau(t) of seed eqs. (2)-(3); the paper defines none of its dynamics.

    Decisions: one scalar trail (the paper writes pheromone(t), no index); initial value
    ``initial``; each iteration it evaporates by ``evaporation`` and the perturbed particles that
    improved on their previous fitness deposit ``evaporation * success_rate`` (the seed: "higher
    fitness particles are used for updating pheromone trails") — so tau tracks how productive
    exploration has been lately and stays between 0 and max(initial, 1). Without a perturbation
    step nothing deposits; configurations without one carry no trail (tau = 1).
    """

    initial: float = 1.0  # tau(0)
    evaporation: float = 0.1  # rho: fraction lost per iteration

    def update(self, tau: float, success_rate: float) -> float:
        return (1.0 - self.evaporation) * tau + self.evaporation * success_rate


# ---------------------------------------------------------------- global-best refinement (seed eq. 2)


@dataclass(frozen=True)
class PheromoneStep:
    """Seed eq. (2): P_g_new = P_g + alpha * tau(t) * dX, kept only if it improves the fitness.

    Decisions: alpha = step_size / i (the paper's "P = i" with step size 2: the move shrinks as
    1/iteration); dX = pbest_a - pbest_b for two random particles — a direction "obtained from
    local particle interactions" whose length follows the swarm's spread; ``tries`` candidates
    per iteration.
    """

    step_size: float = 2.0
    tries: int = 1

    def evaluations(self) -> int:
        return self.tries

    def candidates(self, state, tau, t, rng, span):
        n = len(state.pbest)
        a = rng.integers(0, n, self.tries)
        b = (a + rng.integers(1, n, self.tries)) % n  # a different particle, so dX is never zero by construction
        delta = state.pbest[a] - state.pbest[b]
        return state.gbest + (self.step_size / (t + 1)) * tau * delta


@dataclass(frozen=True)
class ArchiveStep:
    """Improved eq. (2): Gaussian steps around P_g with the ACO_R kernel width of the archive.

    sigma_j = xi * mean_l |x_lj - g_j| over the k best personal bests (Socha & Dorigo 2008), scaled
    by tau; ``tries`` candidates per iteration, the best kept if it improves P_g.
    """

    tries: int = 4
    archive: int = 50  # k
    xi: float = 0.85

    def evaluations(self) -> int:
        return self.tries

    def candidates(self, state, tau, t, rng, span):
        archive = state.pbest[np.argsort(state.pbest_f, kind="stable")[: self.archive]]
        sigma = self.xi * np.sum(np.abs(archive - state.gbest), axis=0) / max(len(archive) - 1, 1)
        return state.gbest + tau * sigma * rng.standard_normal((self.tries, state.gbest.size))


# ---------------------------------------------------------------- population perturbations


def fraction_size(n: int, fraction: float) -> int:
    return int(round(fraction * n))


def pick_fraction(n: int, fraction: float, rng) -> np.ndarray:
    """Indices of round(fraction * n) distinct particles chosen uniformly."""
    return rng.choice(n, size=fraction_size(n, fraction), replace=False)


@dataclass(frozen=True)
class MultiplicativePerturbation:
    """Seed eq. (3), literal: X_new = X (1 + rand * tau(t)), rand ~ U(0, 1) per component.

    For a fraction ``pm`` of particles. Parameters near zero barely move, and every component is
    only scaled away from zero: the weakness the improved variant addresses.
    """

    pm: float = 0.2

    def evaluations(self, n: int) -> int:
        return fraction_size(n, self.pm)

    def apply(self, state, tau, rng, span):
        idx = pick_fraction(len(state.x), self.pm, rng)
        return idx, state.x[idx] * (1.0 + rng.random((len(idx), state.x.shape[1])) * tau)


@dataclass(frozen=True)
class ArchiveSampling:
    """Improved eq. (3): perturbed particles are redrawn from the ACO_R pheromone model.

    The archive is the k best personal bests, ranked; a kernel is chosen with weight
    w_l ~ exp(-(l-1)^2 / (2 q^2 k^2)) and a new point sampled around it with
    sigma_j = xi * mean |x_ej - x_lj| (Socha & Dorigo 2008, k = 50, q = 1e-4, xi = 0.85), scaled by tau.
    """

    pm: float = 0.2
    archive: int = 50
    q: float = 1e-4
    xi: float = 0.85

    def evaluations(self, n: int) -> int:
        return fraction_size(n, self.pm)

    def apply(self, state, tau, rng, span):
        x, pbest = state.x, state.pbest
        idx = pick_fraction(len(x), self.pm, rng)
        order = np.argsort(state.pbest_f, kind="stable")[: self.archive]
        k = len(order)
        ranks = np.arange(k)
        weights = np.exp(-(ranks**2) / (2 * (self.q * k) ** 2 + 1e-300))
        chosen = order[rng.choice(k, size=len(idx), p=weights / weights.sum())]
        archive = pbest[order]
        # sum over the other k - 1 members (the chosen one contributes zero), as Socha & Dorigo write it
        sigma = self.xi * np.sum(np.abs(archive[None, :, :] - pbest[chosen][:, None, :]), axis=1) / max(k - 1, 1)
        return idx, pbest[chosen] + tau * sigma * rng.standard_normal((len(idx), x.shape[1]))


@dataclass(frozen=True)
class BreedingCrossover:
    """BPSO's hybridisation (Løvbjerg, Rasmussen & Krink 2001) plus a random perturbation.

    A fraction ``pm`` of particles is paired at random; each pair is replaced by arithmetic
    crossovers c1 = r p1 + (1 - r) p2, c2 = r p2 + (1 - r) p1 (r ~ U(0,1) per pair). The seed's
    "stochastic perturbation" is read as Gaussian noise of ``sigma`` (fraction of the bounds
    range) added to the children.
    """

    pm: float = 0.2
    sigma: float = 0.01

    def evaluations(self, n: int) -> int:
        return fraction_size(n, self.pm) // 2 * 2  # whole pairs

    def apply(self, state, tau, rng, span):
        x = state.x
        idx = pick_fraction(len(x), self.pm, rng)
        idx = idx[: len(idx) // 2 * 2]
        p1, p2 = x[idx[0::2]], x[idx[1::2]]
        r = rng.random((len(p1), 1))
        children = np.concatenate([r * p1 + (1 - r) * p2, r * p2 + (1 - r) * p1])
        order = np.concatenate([idx[0::2], idx[1::2]])
        noise = rng.standard_normal(children.shape) * self.sigma * span
        return order, children + noise


# ---------------------------------------------------------------- ACO_R solution archive (pso-acor)


@dataclass(frozen=True)
class SolutionArchive:
    """ACO_R's pheromone model (Socha & Dorigo 2008): the k best solutions, Gaussian kernels around them.

    The archive is the k best personal bests, ranked; a guide l is drawn with weight
    w_l ~ exp(-(l-1)^2 / (2 q^2 k^2)) (q = 1e-4: practically always the best) and a new point is
    sampled around it with per-coordinate width sigma_j = xi * sum_e |x_ej - x_lj| / (k - 1).
    ``rotate``: the coordinates are the principal axes of the archive about the guide (the SVD of
    x_e - x_l), so a narrow valley across the parameter axes (dependent DH parameters) is sampled
    along itself: the rotated variant Socha & Dorigo describe for correlated variables.
    """

    k: int = 50
    q: float = 1e-4
    xi: float = 0.85
    rotate: bool = True

    def sample(self, pbest: np.ndarray, pbest_f: np.ndarray, m: int, rng) -> np.ndarray:
        """(m, F) new points from the archive of ``pbest`` (n, F) ranked by ``pbest_f`` (n,)."""
        order = np.argsort(pbest_f, kind="stable")[: self.k]
        k = len(order)
        archive = pbest[order]
        weights = np.exp(-(np.arange(k) ** 2) / (2 * (self.q * k) ** 2 + 1e-300))
        guides = rng.choice(k, size=m, p=weights / weights.sum())
        noise = rng.standard_normal((m, pbest.shape[1]))
        out = np.empty((m, pbest.shape[1]))
        for l in np.unique(guides):
            rows = guides == l
            centre = archive[l]
            offsets = archive - centre  # (k, F): the guide's own row is zero
            if self.rotate:
                _, _, vt = np.linalg.svd(offsets, full_matrices=True)
                sigma = self.xi * np.sum(np.abs(offsets @ vt.T), axis=0) / max(k - 1, 1)
                out[rows] = centre + (noise[rows] * sigma) @ vt
            else:
                sigma = self.xi * np.sum(np.abs(offsets), axis=0) / max(k - 1, 1)
                out[rows] = centre + noise[rows] * sigma
        return out


@dataclass(frozen=True)
class ArchiveKernelSampling:
    """Perturb slot of pso-acor: a fraction ``pm`` of particles is redrawn from the ACO_R archive
    (``SolutionArchive``), unscaled by tau: in ACO_R the archive itself is the pheromone."""

    pm: float = 0.2
    archive: SolutionArchive = SolutionArchive()

    def evaluations(self, n: int) -> int:
        return fraction_size(n, self.pm)

    def apply(self, state, tau, rng, span):
        idx = pick_fraction(len(state.x), self.pm, rng)
        return idx, self.archive.sample(state.pbest, state.pbest_f, len(idx), rng)


@dataclass(frozen=True)
class ArchiveKernelStep:
    """Refine slot of pso-acor: ``tries`` ACO_R samples, the best kept if it improves P_g."""

    tries: int = 10
    archive: SolutionArchive = SolutionArchive()

    def evaluations(self) -> int:
        return self.tries

    def candidates(self, state, tau, t, rng, span):
        return self.archive.sample(state.pbest, state.pbest_f, self.tries, rng)


@dataclass(frozen=True)
class ArchivePhase:
    """A closing phase of ACO_R alone (Socha & Dorigo 2008): the archive is the population.

    Not registered (issue 22 item 5, docs/paper-to-implementation.md): on the dev cases every
    closing phase tried ended worse than the swarm run to the end, the more so the longer the phase.

    ``Swarm(config, finish=ArchivePhase(...))``: from iteration ``start(iterations)`` on the swarm
    stops moving. Each iteration draws the iteration's evaluations as ants in ``batches`` groups;
    after each group the archive (the k best solutions seen, P_g among them) keeps the k best of
    itself and the ants, so its kernels shrink as it converges, as in ACO_R, instead of with the
    collapsed swarm.
    """

    fraction: float = 0.3  # of the iterations, the last ones
    archive: SolutionArchive = SolutionArchive()
    batches: int = 4  # archive updates per iteration
    shrink: float = 1.0  # kernel scale factor after a group that did not improve the archive's best
    grow: float = 1.0  # ... after a group that did; 1 and 1: plain ACO_R

    def __post_init__(self):
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"ArchivePhase.fraction must be within [0, 1], got {self.fraction}")
        if self.batches < 1:
            raise ValueError(f"ArchivePhase.batches must be at least 1, got {self.batches}")
        if not (self.shrink > 0 and self.grow > 0):
            raise ValueError(f"ArchivePhase.shrink and grow must be positive, got {self.shrink}, {self.grow}")

    def start(self, iterations: int) -> int:
        """The first iteration of the phase (0-based) out of ``iterations``."""
        return iterations - int(round(self.fraction * iterations))

    def seed(self, pbest: np.ndarray, pbest_f: np.ndarray, gbest: np.ndarray, gbest_f: float) -> tuple[np.ndarray, np.ndarray]:
        """The starting archive (k, F), (k,) mm, ranked: the k best of the personal bests (n, F) and P_g (F,)."""
        others = ~np.all(pbest == gbest, axis=1)  # P_g is usually one of the personal bests: once in the archive
        x = np.vstack([gbest[None, :], pbest[others]])
        f = np.concatenate([[gbest_f], pbest_f[others]])
        order = np.argsort(f, kind="stable")[: self.archive.k]
        return x[order].copy(), f[order].copy()

    def iterate(self, x, f, scale: float, m: int, fitness, rng, clip):
        """One iteration of ``m`` ants from the ranked archive ``x`` (k, F), ``f`` (k,) mm.

        Returns the new archive (x, f), the kernel scale (a factor on xi) and the ants' fitness
        (m,). ``fitness``: (K, F) -> (K,) mm, +inf past the budget (never kept: it ranks last);
        ``clip``: (K, F) -> (K, F) into the bounds. The scale follows a success rule: times
        ``grow`` after a group whose best ant beat the archive's best, times ``shrink`` otherwise.
        """
        sizes = [len(part) for part in np.array_split(np.arange(m), self.batches) if len(part)]
        seen = []
        for size in sizes:
            archive = replace(self.archive, xi=self.archive.xi * scale)
            ants = clip(archive.sample(x, f, size, rng))
            ants_f = fitness(ants)
            seen.append(ants_f)
            scale *= self.grow if np.min(ants_f) < f[0] else self.shrink
            x, f = _keep_best(np.vstack([x, ants]), np.concatenate([f, ants_f]), len(x))
        return x, f, scale, np.concatenate(seen)


def _keep_best(x: np.ndarray, f: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k best rows of x (n, F) by f (n,), ranked; ties keep the earlier row (the archive's over an ant's)."""
    keep = np.argsort(f, kind="stable")[:k]
    return x[keep], f[keep]
