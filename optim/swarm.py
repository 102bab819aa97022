"""One particle-swarm core; PSO, WPSO, BPSO and PSO-ACO are configurations of it.

The step is global-best PSO with an inertia schedule, velocity clamping and absorbing bounds,
followed by two optional named slots: ``perturb`` (population-level diversity: seed eq. (3), or
breeding crossover) and ``refine`` (a move of the global best: seed eq. (2)). A pheromone trail
exists when either slot uses it. An ablation is ``dataclasses.replace(config, refine=None)``.
Each slot's contract is a protocol of optim/protocols.py (InertiaSchedule, Perturbation,
Refinement, PheromoneModel). ``Swarm`` is the identifier: a population method of the driver
(optim/driver.py), whose start and step are ``swarm_steps``.
"""

from __future__ import annotations

from dataclasses import dataclass, is_dataclass

import numpy as np

from . import swarm_kernels as kernels
from .budget import DEFAULT_BUDGET, Evaluations, planned_iterations
from .driver import Row, Steps, drive
from .operators import ArchivePhase, ConstantInertia
from .problem import Problem
from .protocols import Callback, InertiaSchedule, Perturbation, PheromoneModel, Refinement
from .result import Result


@dataclass(frozen=True)
class SwarmConfig:
    particles: int = 200  # seed section 4
    iterations: int = 200
    c1: float = 1.49  # cognitive pull (towards the particle's own best)
    c2: float = 1.49  # social pull (towards the global best)
    inertia: InertiaSchedule = ConstantInertia()  # schedule: (t, t_max) -> w
    velocity_clamp: float = 0.5  # |v_j| <= clamp * (upper_j - lower_j); the paper gives none
    perturb: Perturbation | None = None  # population perturbation: apply(state, tau, rng, span) -> (idx, x_new)
    refine: Refinement | None = None  # global-best move: candidates(state, tau, t, rng, span) -> (K, F)
    pheromone: PheromoneModel | None = None  # tau(t); None means tau = 1 throughout

    def evaluations_per_iteration(self) -> int:
        """Fitness evaluations of one whole iteration: the moved swarm, perturbed particles, refine candidates."""
        extra_perturb = self.perturb.evaluations(self.particles) if self.perturb is not None else 0
        extra_refine = self.refine.evaluations() if self.refine is not None else 0
        return self.particles + extra_perturb + extra_refine

    def describe(self) -> dict:
        """Every hyperparameter, with operators named by their repr."""
        out = {}
        for key, value in self.__dict__.items():
            out[key] = repr(value) if is_dataclass(value) else value
        return out


@dataclass
class SwarmState:
    x: np.ndarray  # (n, F) positions
    v: np.ndarray  # (n, F) velocities
    f: np.ndarray  # (n,) current fitness
    pbest: np.ndarray  # (n, F) personal best positions
    pbest_f: np.ndarray  # (n,)
    gbest: np.ndarray  # (F,) global best position
    gbest_f: float
    tau: float  # pheromone level


@dataclass(frozen=True)
class Swarm:
    """The swarm identifier of ``config``: run by the population driver (optim/driver.py) with ``swarm_steps``."""

    config: SwarmConfig
    finish: ArchivePhase | None = None  # a closing phase of ACO_R alone (pso-acor); None: the swarm to the end

    def minimum_budget(self, n_free: int) -> int:
        return self.config.particles

    def planned_iterations(self, budget: int | None, n_free: int) -> int:
        return planned_iterations(budget, self.config.particles, self.config.evaluations_per_iteration(), self.config.iterations)

    def run_config(self, budget: int | None, iterations: int) -> dict:
        extra = {} if self.finish is None else {"finish": repr(self.finish)}
        return {**self.config.describe(), **extra, "iterations": iterations, "budget": budget}

    def steps(self, problem: Problem, evaluate: Evaluations, rng: np.random.Generator, iterations: int) -> Steps:
        return swarm_steps(problem, self.config, evaluate, rng, iterations, finish=self.finish)

    def solve(
        self, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, method: str = "swarm", budget: int | None = DEFAULT_BUDGET
    ) -> Result:
        return drive(self, problem, rng=rng, callback=callback, name=method, budget=budget)


def run_swarm(
    problem: Problem, config: SwarmConfig, *, rng: np.random.Generator, method: str = "swarm", callback=None, budget: int | None = None
) -> Result:
    """Run the configured swarm. ``budget``: fitness evaluations (optim/budget.py); None runs ``config.iterations``."""
    return Swarm(config).solve(problem, rng=rng, callback=callback, method=method, budget=budget)


def swarm_steps(
    problem: Problem, config: SwarmConfig, fitness: Evaluations, rng: np.random.Generator, iterations: int, *, finish: ArchivePhase | None = None
) -> Steps:
    """The swarm's start and its iterations for the driver: a Row per iteration, then (gbest (F,), its fitness mm).

    ``finish``: the last iterations are that phase's instead (``_archive_phase``), at the same cost per iteration.
    """
    lower, upper = problem.free_lower, problem.free_upper
    span = upper - lower
    vmax = config.velocity_clamp * span
    inv_span = 1.0 / span
    n, dims = config.particles, problem.n_free

    x = rng.uniform(lower, upper, (n, dims))
    v = rng.uniform(-1.0, 1.0, (n, dims)) * 0.1 * span
    f = fitness(x)
    best = int(np.argmin(f))
    tau0 = config.pheromone.initial if config.pheromone else 1.0
    state = SwarmState(x, v, f, x.copy(), f.copy(), x[best].copy(), float(f[best]), tau0)
    uses_tau = config.pheromone is not None

    r = np.empty((2, n, dims))
    swarm_iterations = iterations if finish is None else finish.start(iterations)
    for t in range(swarm_iterations):
        w = config.inertia(t, iterations - 1)
        rng.random(out=r)  # r1 then r2: the same draws as two calls of (n, F)
        kernels.move(state.x, state.v, state.pbest, state.gbest, r, w, config.c1, config.c2, vmax, lower, upper)
        state.f = fitness(state.x)
        _update_bests(state)

        trials = improved = 0  # perturbed particles, and those that improved: the pheromone deposit
        if config.perturb is not None and not fitness.exhausted:
            idx, trial = config.perturb.apply(state, state.tau, rng, span)
            trial = kernels.clip_rows(np.ascontiguousarray(trial, dtype=float), lower, upper)
            trial_f = fitness(trial)
            improved, k = kernels.accept_trials(state.x, state.f, idx, trial, trial_f, state.pbest, state.pbest_f)
            trials = len(idx)
            _take_best(state, k)
        if config.refine is not None and not fitness.exhausted:
            cand = kernels.clip_rows(np.ascontiguousarray(config.refine.candidates(state, state.tau, t, rng, span), dtype=float), lower, upper)
            cand_f = fitness(cand)
            k = int(np.argmin(cand_f))
            if cand_f[k] < state.gbest_f:  # seed: the moved global best replaces it only if better
                state.gbest, state.gbest_f = cand[k].copy(), float(cand_f[k])
        if config.pheromone is not None:
            state.tau = config.pheromone.update(state.tau, improved / trials if trials else 0.0)

        mean, diversity = kernels.iteration_stats(state.x, state.f, inv_span)  # a partial last iteration leaves +inf in f
        yield Row(state.gbest_f, mean, state.gbest, state.tau if uses_tau else None, diversity)
    if finish is not None and swarm_iterations < iterations:
        return (yield from _archive_phase(state, finish, config.evaluations_per_iteration(), fitness, rng, iterations - swarm_iterations, problem, uses_tau))
    return state.gbest, state.gbest_f


def _archive_phase(
    state: SwarmState, finish: ArchivePhase, m: int, fitness: Evaluations, rng, iterations: int, problem: Problem, uses_tau: bool
) -> Steps:
    """``iterations`` iterations of ``m`` ants of ACO_R alone, from the swarm's personal bests and P_g (operators.ArchivePhase).

    A Row per iteration (best: the archive's first, mean: the iteration's evaluated ants), then (x (F,), fitness mm).
    """
    lower, upper = problem.free_lower, problem.free_upper
    inv_span = 1.0 / (upper - lower)
    x, f = finish.seed(state.pbest, state.pbest_f, state.gbest, state.gbest_f)

    def clip(a: np.ndarray) -> np.ndarray:
        return kernels.clip_rows(np.ascontiguousarray(a, dtype=float), lower, upper)

    scale = 1.0  # the kernel scale of the success rule: 1, plain ACO_R, until a group moves it
    for _ in range(iterations):
        x, f, scale, ants_f = finish.iterate(x, f, scale, m, fitness, rng, clip)
        finite = ants_f[np.isfinite(ants_f)]
        _, diversity = kernels.iteration_stats(x, f, inv_span)
        tau = state.tau if uses_tau else None  # the trail stands still in the phase: its last value, so the trace stays whole
        yield Row(float(f[0]), float(finite.mean()) if len(finite) else float("inf"), x[0].copy(), tau, diversity)
    return x[0].copy(), float(f[0])


def _update_bests(state: SwarmState) -> None:
    _take_best(state, kernels.keep_bests(state.x, state.f, state.pbest, state.pbest_f))


def _take_best(state: SwarmState, k: int) -> None:
    """The best personal best k becomes the global best if it beats it."""
    if state.pbest_f[k] < state.gbest_f:
        state.gbest, state.gbest_f = state.pbest[k].copy(), float(state.pbest_f[k])
