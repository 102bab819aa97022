"""The one table of identification methods: name -> configured identifier.

The CLI, ``compare``, studies and the tests all read METHODS; a method is tested the moment it
is registered here. Every identifier has ``solve(problem, *, rng, callback=None, method=name,
budget=DEFAULT_BUDGET)`` and ``planned_iterations(budget, n_free)`` (history rows it will
produce, None if unknown in advance). ``budget`` is in fitness evaluations (optim/budget.py);
the global methods stop at it, LM (a local method that converges in a few dozen iterations)
ignores it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from calsim.files.exceptions import InputError

from . import defaults, operators as op
from .budget import DEFAULT_BUDGET, planned_iterations
from .cmaes import CMAES
from .global_methods import DifferentialEvolution, GeneticAlgorithm, GreyWolf, SimulatedAnnealing
from .local import LevenbergMarquardt, Memetic
from .robust import RobustLeastSquares
from .swarm import SwarmConfig, run_swarm


@dataclass(frozen=True)
class Swarm:
    config: SwarmConfig

    def minimum_budget(self, n_free: int) -> int:
        return self.config.particles

    def planned_iterations(self, budget: int | None, n_free: int) -> int:
        return planned_iterations(budget, self.config.particles, self.config.evaluations_per_iteration(), self.config.iterations)

    def solve(self, problem, *, rng, callback=None, method="swarm", budget: int | None = DEFAULT_BUDGET):
        return run_swarm(problem, self.config, rng=rng, method=method, callback=callback, budget=budget)


PSO = SwarmConfig(inertia=op.ConstantInertia())
WPSO = replace(PSO, inertia=op.LinearInertia())  # seed eq. (4)
BPSO = replace(WPSO, perturb=op.BreedingCrossover())
PSO_ACO = replace(
    WPSO, perturb=op.MultiplicativePerturbation(), refine=op.PheromoneStep(), pheromone=op.PheromoneTrail()
)  # the seed's algorithm read literally: eqs. (2)-(4)
PSO_ACO_PLUS = replace(PSO_ACO, perturb=op.ArchiveSampling(), refine=op.ArchiveStep())  # ACO_R pheromone model
# PSO-ACO_R (beyond the paper, docs/paper-to-implementation.md): ACO_R's archive sampling in both slots, rotated
# kernels, no tau (the archive is the pheromone); 100 particles, pm = 0.2, 40 refine samples: tuned on dev cases
PSO_ACOR = replace(
    WPSO, particles=100, perturb=op.ArchiveKernelSampling(pm=0.2), refine=op.ArchiveKernelStep(tries=40), pheromone=None
)


@dataclass(frozen=True)
class Method:
    name: str
    identifier: object
    summary: str
    family: str  # "swarm", "local", "global", "memetic"


_ENTRIES = [
    Method("pso", Swarm(PSO), "global-best PSO, constant inertia 0.729", "swarm"),
    Method("wpso", Swarm(WPSO), "PSO with inertia falling linearly 0.8 -> 0.4 (seed eq. 4)", "swarm"),
    Method("bpso", Swarm(BPSO), "WPSO + breeding crossover and random perturbation of pm = 0.2 of particles", "swarm"),
    Method("pso-aco", Swarm(PSO_ACO), "the seed's PSO-ACO, literal: WPSO + eq. 2 pheromone step + eq. 3 multiplicative perturbation", "swarm"),
    Method("pso-aco+", Swarm(PSO_ACO_PLUS), "PSO-ACO with the ACO_R pheromone model for eqs. 2 and 3", "swarm"),
    Method("pso-acor", Swarm(PSO_ACOR), "PSO-ACO_R hybrid (beyond the paper): WPSO + ACO_R archive sampling (k 50, q 1e-4, xi 0.85, rotated kernels)", "swarm"),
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
    Method("cmaes", CMAES(), "CMA-ES (pycma, population 50, box rescaled to [-1, 1], repaired onto the box and penalised)", "global"),
    Method("pso-aco+lm", Memetic(Swarm(PSO_ACO), LevenbergMarquardt()), "memetic: pso-aco, then LM polish", "memetic"),
    Method("cmaes+lm", Memetic(CMAES(), LevenbergMarquardt()), "memetic: CMA-ES, then LM polish", "memetic"),
]
METHODS: dict[str, Method] = {m.name: m for m in _ENTRIES}
DEFAULT_METHOD = defaults.DEFAULT_METHOD  # a plain value in defaults.py, so the help imports no identifier


def get_method(name: str) -> Method:
    if name not in METHODS:
        raise InputError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    return METHODS[name]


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


def check_method_budget(name: str, budget: int | None, n_free: int) -> None:
    """InputError if ``budget`` cannot pay for the method's starting population (checked before any work)."""
    least = get_method(name).identifier.minimum_budget(n_free)
    if budget is not None and budget < least:
        raise InputError(f"--budget {budget} is below the {least} evaluations {name} needs to start (its first population)")


def solve(name: str, problem, *, rng, callback=None, budget: int | None = DEFAULT_BUDGET):
    method = get_method(name)
    return method.identifier.solve(problem, rng=rng, callback=callback, method=name, budget=budget)
