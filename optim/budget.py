"""Evaluation budgets: every global identifier stops after the same number of fitness evaluations.

A budget is a number of single-vector evaluations of seed eq. (1) (``problem.fitness`` on one
row of a batch). ``DEFAULT_BUDGET`` is the seed's 200 particles x 200 iterations; ``None``
(``--budget paper`` on the command line) keeps the other reading of the paper, each method's
configured iteration count, whatever it costs in evaluations (a swarm with a perturbation step
then spends more than 40,000).

How a method meets its budget (docs/budgets.md): the iteration
count is derived from the budget (enough iterations to spend it, so schedules such as the
falling inertia weight run their whole course), and the last iteration is partial when the
budget does not divide into whole iterations: only the first rows of its batch are evaluated,
the others count as not evaluated (fitness +inf, never accepted as a best). The count then ends
exactly on the budget.
"""

from __future__ import annotations

import math

import numpy as np

from calsim.files.exceptions import InputError

DEFAULT_BUDGET = 40_000  # seed section 4: 200 particles x 200 iterations
# The largest budget accepted (issue 17, defect 10: 10**9 ran on): 2,500 times the default. At the
# README's measured rates that is ~2.5 min of pso-aco and ~3 h of cmaes; more asks for days.
MAX_BUDGET = 10**8


def check_budget_limit(budget: int | None, what: str = "budget") -> None:
    """Refuse a budget above MAX_BUDGET (``what`` names it in the message)."""
    if budget is not None and budget > MAX_BUDGET:
        raise InputError(f"{what} must be at most {MAX_BUDGET:.0e} fitness evaluations ({MAX_BUDGET // DEFAULT_BUDGET:,} times the default {DEFAULT_BUDGET:,}), got {budget}")


def planned_iterations(budget: int | None, initial: int, per_iteration: int, configured: int) -> int:
    """Iterations a method runs: ``configured`` without a budget, else enough to spend it.

    initial: evaluations before the first iteration (the starting population); per_iteration:
    evaluations of one whole iteration. The last of the returned iterations may be partial.
    """
    if budget is None:
        return configured
    return max(0, math.ceil((budget - initial) / per_iteration))


def check_budget(budget: int | None, initial: int) -> None:
    """A budget must at least pay for the starting population."""
    if budget is not None and budget < initial:
        raise InputError(f"an evaluation budget of {budget} does not cover the starting population of {initial}")


class Evaluations:
    """problem.fitness behind a counter; with a budget it never evaluates past it.

    ``__call__(x)`` (K, F) -> (K,) mm: the first ``min(K, remaining)`` rows are evaluated, the
    rest get +inf (not evaluated). ``nfev`` is the number of rows actually evaluated.
    """

    def __init__(self, fitness, budget: int | None):
        self.fitness = fitness
        self.budget = budget
        self.nfev = 0

    @property
    def remaining(self) -> int | None:
        return None if self.budget is None else self.budget - self.nfev

    @property
    def exhausted(self) -> bool:
        return self.budget is not None and self.nfev >= self.budget

    def __call__(self, x: np.ndarray) -> np.ndarray:
        k = len(x) if self.budget is None else max(0, min(len(x), self.budget - self.nfev))
        if k == len(x):
            self.nfev += k
            return self.fitness(x)
        out = np.full(len(x), np.inf)
        if k:
            out[:k] = self.fitness(x[:k])
        self.nfev += k
        return out


def finite_mean(f: np.ndarray) -> float:
    """Mean of the evaluated entries (a partial last iteration leaves +inf in the others)."""
    done = np.isfinite(f)
    return float(np.mean(f)) if done.all() else float(np.mean(f[done])) if done.any() else float("nan")
