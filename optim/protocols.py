"""The extension points, typed: what an identifier and a swarm operator must offer.

These are ``typing.Protocol`` classes: structural, nothing to inherit. A new method is one class
with the members of ``Identifier``; a type checker checks its signatures, and the registry
(optim/registry.py) refuses at once an object that lacks a member (``runtime_checkable``:
``isinstance`` checks that the members exist, not their signatures). A swarm variant is a
``SwarmConfig`` (optim/swarm.py) whose slots hold an ``InertiaSchedule``, a ``Perturbation``, a
``Refinement`` and a ``PheromoneModel``. The identification model's protocol,
``IdentificationModel``, lives beside the base class that implements most of it
(optim/idmodels/base.py), and ``PopulationMethod`` (a start and a step for the population
driver) beside the driver (optim/driver.py); both are re-exported here.

Units: fitness is seed eq. (1), mm; ``budget`` counts single-vector fitness evaluations
(optim/budget.py); positions are in the problem's free-parameter space, (F,) or (K, F).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Protocol, runtime_checkable

import numpy as np

from .driver import PopulationMethod
from .idmodels.base import IdentificationModel

if TYPE_CHECKING:
    from .problem import Problem
    from .result import Result
    from .swarm import SwarmState

Callback = Callable[[int, float], None]  # progress: (iteration, best-so-far fitness mm)


@runtime_checkable
class Identifier(Protocol):
    """An identification method: what ``calibrate``, ``compare``, studies and the CLI call.

    ``solve`` searches ``problem``'s free parameters with the generator ``rng`` (its only source of
    randomness: same generator state, same Result) and stops at ``budget`` evaluations (None: its
    configured iterations; a local method may ignore the budget). ``method`` is the name the
    Result records. ``callback(iteration, best_mm)`` is called once per history row.
    ``planned_iterations``: the history rows it will produce (the CLI's progress bar), None if
    unknown in advance. ``minimum_budget``: the evaluations it needs before its first iteration
    (its starting population; 0 for a local method); a smaller budget is refused before any work.
    """

    def solve(
        self, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, method: str = ..., budget: int | None = ...
    ) -> Result: ...

    def planned_iterations(self, budget: int | None, n_free: int) -> int | None: ...

    def minimum_budget(self, n_free: int) -> int: ...


# ---------------------------------------------------------------- the swarm's operator slots (optim/swarm.py, optim/operators.py)


@runtime_checkable
class InertiaSchedule(Protocol):
    """``w(t, t_max)``: the inertia weight of iteration t in 0..t_max (t_max = iterations - 1)."""

    def __call__(self, t: int, t_max: int) -> float: ...


@runtime_checkable
class Perturbation(Protocol):
    """Population perturbation (seed eq. 3, breeding): trial positions for some particles.

    ``apply`` returns (idx (M,) int, x_new (M, F)): the particles perturbed and their trial
    positions (the swarm clips them to the box and keeps each one that improves); ``evaluations(n)``
    is M for a swarm of n, the evaluations the slot costs per iteration.
    """

    def evaluations(self, n: int) -> int: ...

    def apply(self, state: SwarmState, tau: float, rng: np.random.Generator, span: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class Refinement(Protocol):
    """Global-best move (seed eq. 2): ``candidates`` (K, F) for P_g at iteration t (0-based); the best replaces P_g if it is better.

    ``evaluations()`` is K, the evaluations the slot costs per iteration.
    """

    def evaluations(self) -> int: ...

    def candidates(self, state: SwarmState, tau: float, t: int, rng: np.random.Generator, span: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class PheromoneModel(Protocol):
    """The pheromone level tau: ``initial`` at t = 0, then ``update(tau, success_rate)`` after each iteration.

    success_rate: the share of perturbed particles that improved in that iteration (0 without any).
    """

    @property
    def initial(self) -> float: ...

    def update(self, tau: float, success_rate: float) -> float: ...


__all__ = ["Callback", "IdentificationModel", "Identifier", "InertiaSchedule", "Perturbation", "PheromoneModel", "PopulationMethod", "Refinement"]
