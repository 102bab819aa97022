"""One driver for the population methods: the swarms, GA and GWO plug in their start and their step.

A population method (``PopulationMethod``) writes only what is its own, as a generator
``steps(problem, evaluate, rng, iterations)``: it draws and evaluates its starting population,
then yields one ``Row`` per iteration and finally returns its answer (x_free (F,), fitness mm).
Every evaluation goes through ``evaluate`` (optim/budget.py, ``Evaluations``: (K, F) -> (K,) mm,
+inf past the budget). ``drive`` owns everything else, the same for every method: the budget
check against the starting population, the evaluation count, the iteration count derived from
the budget, the timer, the history and the progress callback, and the Result.

``Run`` is that bookkeeping without the loop, for methods whose generation loop belongs to a
library with no ask/tell interface (scipy's differential evolution and dual annealing,
optim/global_methods.py): they record rows from scipy's callback and end with ``Run.result``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Generator, Protocol, runtime_checkable

import numpy as np

from .budget import Evaluations, check_budget
from .result import HistoryRecorder, Result, StopReason

if TYPE_CHECKING:
    from .problem import Problem
    from .protocols import Callback


@dataclass(frozen=True)
class Row:
    """One iteration of the history (fitness: seed eq. (1), mm)."""

    best: float  # best-so-far fitness
    mean: float  # mean fitness of the iteration's evaluated population
    x: np.ndarray | None = None  # (F,) the best free-parameter vector so far; None: no trace
    pheromone: float | None = None  # the pheromone level, where the method has one
    diversity: float | None = None  # mean distance to the centroid, bounds-normalised units


Steps = Generator[Row, None, tuple[np.ndarray, float]]  # yields a Row per iteration, returns (x_free (F,), fitness mm)


@runtime_checkable
class PopulationMethod(Protocol):
    """What a method gives ``drive``: its start and step (``steps``), its costs and its configuration."""

    def minimum_budget(self, n_free: int) -> int: ...  # evaluations of the starting population

    def planned_iterations(self, budget: int | None, n_free: int) -> int: ...  # iterations run for ``budget``

    def run_config(self, budget: int | None, iterations: int) -> dict: ...  # Result.config: every hyperparameter, JSON-ready

    def steps(self, problem: Problem, evaluate: Evaluations, rng: np.random.Generator, iterations: int) -> Steps: ...


class Run:
    """One run's bookkeeping: the timer (started here), the budget-counted evaluations, the history, the Result.

    ``initial``: evaluations the method needs before its first iteration; a smaller budget is an
    InputError here, before any work.
    """

    def __init__(self, problem: Problem, *, method: str, callback: Callback | None, budget: int | None, initial: int):
        self.started = time.perf_counter()
        check_budget(budget, initial)
        self.problem, self.method, self.budget = problem, method, budget
        self.evaluate = Evaluations(problem.fitness, budget)
        self.recorder = HistoryRecorder(callback)

    @property
    def iterations(self) -> int:
        """History rows recorded so far."""
        return len(self.recorder.rows)

    def record(self, row: Row, *, nfev: int | None = None) -> None:
        """One history row (and the callback); ``nfev`` defaults to the evaluations counted so far."""
        x = None if row.x is None else self.problem.full(row.x)
        self.recorder.record(row.best, row.mean, row.pheromone, row.diversity, x=x, nfev=self.evaluate.nfev if nfev is None else nfev)

    def result(self, x_free, fun, *, nit: int, config: dict, status: StopReason | None = None, nfev: int | None = None) -> Result:
        """The Result of the answer ``x_free`` (F,); status defaults to the budget's (evaluations, or iterations without one)."""
        if status is None:
            status = StopReason.MAX_ITERATIONS if self.budget is None else StopReason.MAX_EVALUATIONS
        return Result(
            method=self.method,
            x=self.problem.full(x_free),
            fun=float(fun),
            nfev=int(self.evaluate.nfev if nfev is None else nfev),
            nit=int(nit),
            status=status,
            history=self.recorder.history(),
            config=config,
            identified=self.problem.free.copy(),
            wall_s=time.perf_counter() - self.started,
        )


def drive(
    method: PopulationMethod, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, name: str, budget: int | None
) -> Result:
    """Run ``method`` on ``problem`` within ``budget`` evaluations (None: its configured iterations); the Result records ``name``."""
    run = Run(problem, method=name, callback=callback, budget=budget, initial=method.minimum_budget(problem.n_free))
    iterations = method.planned_iterations(budget, problem.n_free)
    steps = method.steps(problem, run.evaluate, rng, iterations)
    while True:
        try:
            row = next(steps)
        except StopIteration as done:
            x, fun = done.value
            break
        run.record(row)
    return run.result(x, fun, nit=run.iterations, config=method.run_config(budget, iterations))
