"""The one table of identification methods: name -> configured identifier.

The CLI, ``compare``, studies and the tests all read METHODS; a method is tested the moment it
is registered here. Every identifier satisfies the ``Identifier`` protocol (optim/protocols.py):
``solve(problem, *, rng, callback=None, method=name, budget=DEFAULT_BUDGET) -> Result``,
``planned_iterations(budget, n_free)`` (history rows it will produce, None if unknown in advance)
and ``minimum_budget(n_free)``; an entry whose identifier lacks one is refused when the table is
built. ``budget`` is in fitness evaluations (optim/budget.py); the global methods stop at it, LM
(a local method that converges in a few dozen iterations) ignores it.

``resolve_method`` (alias ``get_method``) turns what a caller passes as ``method`` into an entry:
a registered name, or any object that satisfies ``Identifier`` (as scipy accepts a callable).
An object's entry records its ``name`` attribute (a non-empty string) or else its class name, in
``Result.method`` and result.json; its ``family`` attribute if it has one, else "global" (a
bounded search: the bounds warning applies and the covariance is evaluated at a least-squares
polish of its answer, optim/covariance_point.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calsim.files.exceptions import InputError

from . import defaults, operators as op
from .budget import DEFAULT_BUDGET
from .cmaes import CMAES
from .global_methods import DifferentialEvolution, GeneticAlgorithm, GreyWolf, SimulatedAnnealing
from .local import LevenbergMarquardt, Memetic
from .protocols import Callback, Identifier
from .problem import Problem
from .result import Result
from .robust import RobustLeastSquares
from .swarm import Swarm, SwarmConfig

FAMILIES = ("swarm", "local", "global", "memetic")  # what calibrate() reads from a family: optim/calibration.py, covariance_point.py


PSO = SwarmConfig(inertia=op.ConstantInertia())
WPSO = replace(PSO, inertia=op.LinearInertia())  # seed eq. (4)
BPSO = replace(WPSO, perturb=op.BreedingCrossover())
PSO_ACO = replace(
    WPSO, perturb=op.MultiplicativePerturbation(), refine=op.PheromoneStep(), pheromone=op.PheromoneTrail()
)  # the seed's algorithm read literally: eqs. (2)-(4)
PSO_ACO_PLUS = replace(PSO_ACO, perturb=op.ArchiveSampling(), refine=op.ArchiveStep())  # ACO_R pheromone model
# PSO-ACO_R (beyond the paper, docs/paper-to-implementation.md): ACO_R's archive sampling in both slots, rotated
# kernels, no tau (the archive is the pheromone); 70 particles, archive k = 40, pm = 0.2, 40 refine samples: tuned on dev cases
PSO_ACOR = replace(
    WPSO,
    particles=70,
    perturb=op.ArchiveKernelSampling(pm=0.2, archive=op.SolutionArchive(k=40)),
    refine=op.ArchiveKernelStep(tries=40, archive=op.SolutionArchive(k=40)),
    pheromone=None,
)


@dataclass(frozen=True)
class Method:
    name: str
    identifier: Identifier
    summary: str
    family: str  # one of FAMILIES

    def __post_init__(self):
        check_identifier(self.identifier)
        if self.family not in FAMILIES:
            raise ValueError(f"method {self.name!r}: family {self.family!r} is not one of {', '.join(FAMILIES)}")


PROTOCOL_MEMBERS = ("solve", "planned_iterations", "minimum_budget")  # the members of Identifier (optim/protocols.py)


def check_identifier(identifier: object) -> None:
    """TypeError naming the missing members unless ``identifier`` satisfies the Identifier protocol."""
    missing = [m for m in PROTOCOL_MEMBERS if not callable(getattr(identifier, m, None))]
    if missing or not isinstance(identifier, Identifier):
        raise TypeError(
            f"a method is a registered name (calsim methods) or an identifier with {', '.join(PROTOCOL_MEMBERS)} "
            f"(optim/protocols.py, Identifier); {type(identifier).__name__} has no {', '.join(missing)}"
        )


_ENTRIES = [
    Method("pso", Swarm(PSO), "global-best PSO, constant inertia 0.729", "swarm"),
    Method("wpso", Swarm(WPSO), "PSO with inertia falling linearly 0.8 -> 0.4 (seed eq. 4)", "swarm"),
    Method("bpso", Swarm(BPSO), "WPSO + breeding crossover and random perturbation of pm = 0.2 of particles", "swarm"),
    Method("pso-aco", Swarm(PSO_ACO), "the seed's PSO-ACO, literal: WPSO + eq. 2 pheromone step + eq. 3 multiplicative perturbation", "swarm"),
    Method("pso-aco+", Swarm(PSO_ACO_PLUS), "PSO-ACO with the ACO_R pheromone model for eqs. 2 and 3", "swarm"),
    Method("pso-acor", Swarm(PSO_ACOR), "PSO-ACO_R hybrid (beyond the paper): WPSO, 70 particles + ACO_R archive sampling (k 40, q 1e-4, xi 0.85, rotated kernels)", "swarm"),
    Method("pso-aco-no-eq2", Swarm(replace(PSO_ACO, refine=None)), "ablation: pso-aco without the global-best move", "swarm"),
    Method(
        "pso-aco-no-eq3",
        Swarm(replace(PSO_ACO, perturb=None, pheromone=None)),  # no perturbed particles: nothing deposits, tau = 1
        "ablation: pso-aco without the population perturbation (and so without a trail: tau = 1)",
        "swarm",
    ),
    Method("lm", LevenbergMarquardt(), "Levenberg-Marquardt (scipy MINPACK) on the identifiable parameters", "local"),
    Method("lm-robust", RobustLeastSquares(), "LM, then soft_l1 refits and exclusion of poses beyond 4.5 sigma (outlier-tolerant)", "local"),
    Method("de", DifferentialEvolution(), "differential evolution (scipy, vectorised)", "global"),
    Method("sa", SimulatedAnnealing(), "simulated annealing (scipy dual_annealing, no local search)", "global"),
    Method("ga", GeneticAlgorithm(), "real-coded genetic algorithm", "global"),
    Method("gwo", GreyWolf(), "grey wolf optimiser", "global"),
    Method("cmaes", CMAES(), "CMA-ES (fcmaes, population 50, box rescaled to [-1, 1], repaired onto the box and penalised)", "global"),
    Method("pso-aco+lm", Memetic(Swarm(PSO_ACO), LevenbergMarquardt()), "memetic: pso-aco, then LM polish", "memetic"),
    Method("cmaes+lm", Memetic(CMAES(), LevenbergMarquardt()), "memetic: CMA-ES, then LM polish", "memetic"),
]
METHODS: dict[str, Method] = {m.name: m for m in _ENTRIES}
DEFAULT_METHOD = defaults.DEFAULT_METHOD  # a plain value in defaults.py, so the help imports no identifier


def resolve_method(method: str | Identifier | Method) -> Method:
    """The entry of a registered name (InputError if unknown), or an entry for an identifier object.

    An object's name is its ``name`` attribute if that is a non-empty string, else its class name;
    a name a registered method already has is refused (result.json would claim that method).
    An object that does not satisfy ``Identifier`` is a TypeError naming what it lacks.
    """
    if isinstance(method, str):
        if method not in METHODS:
            raise InputError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
        return METHODS[method]
    if isinstance(method, Method):
        return method
    check_identifier(method)
    name = getattr(method, "name", None)
    name = name.strip() if isinstance(name, str) and name.strip() else type(method).__name__
    if name in METHODS:
        raise ValueError(f"identifier {method!r} is named {name!r}, a registered method's name; give it another name")
    summary = (type(method).__doc__ or "").strip().split("\n")[0]
    return Method(name, method, summary, getattr(method, "family", "global"))


get_method = resolve_method  # the name every caller used before objects were accepted


ROBUST_VARIANTS = {"lm": "lm-robust", "lm-robust": "lm-robust"}  # --robust: method -> its outlier-tolerant variant


def robust_variant(name: str) -> str:
    """The registered outlier-tolerant variant of a method (``--robust``)."""
    get_method(name)
    if name not in ROBUST_VARIANTS:
        raise InputError(
            f"--robust is available for {', '.join(sorted(set(ROBUST_VARIANTS) - set(ROBUST_VARIANTS.values())))}; "
            f"{name} scores seed eq. (1), a sum of distances, which already bounds each outlier's pull"
        )
    return ROBUST_VARIANTS[name]


def check_method_budget(method: str | Identifier, budget: int | None, n_free: int) -> None:
    """InputError if ``budget`` cannot pay for the method's starting population (checked before any work)."""
    entry = resolve_method(method)
    least = entry.identifier.minimum_budget(n_free)
    if budget is not None and budget < least:
        raise InputError(f"--budget {budget} is below the {least} evaluations {entry.name} needs to start (its first population)")


def solve(
    method: str | Identifier, problem: Problem, *, rng: np.random.Generator, callback: Callback | None = None, budget: int | None = DEFAULT_BUDGET
) -> Result:
    """Run a registered method (or an identifier object) on ``problem``; the Result records the entry's name."""
    entry = resolve_method(method)
    return entry.identifier.solve(problem, rng=rng, callback=callback, method=entry.name, budget=budget)
