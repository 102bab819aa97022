"""The typed extension points (optim/protocols.py): every registered piece satisfies its protocol,
and calibrate() takes an identifier object as well as a registered name."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim import operators
from calsim.optim.calibration import calibrate
from calsim.optim.idmodels import MODELS, MODIFIERS, build_model
from calsim.optim.problem import Problem
from calsim.optim.protocols import IdentificationModel, Identifier, InertiaSchedule, Perturbation, PheromoneModel, Refinement
from calsim.optim.registry import METHODS, Method, Swarm, resolve_method
from calsim.optim.result import HistoryRecorder, Result, StopReason

DATA = Path(__file__).resolve().parent.parent / "data"
SLOTS = {"inertia": InertiaSchedule, "perturb": Perturbation, "refine": Refinement, "pheromone": PheromoneModel}


@pytest.mark.parametrize("name", list(METHODS))
def test_every_registered_identifier_satisfies_the_identifier_protocol(name):
    assert isinstance(METHODS[name].identifier, Identifier)


@pytest.mark.parametrize("name", [m + suffix for m in MODELS for suffix in ("", *(f"+{mod}" for mod in MODIFIERS))])
def test_every_registered_model_satisfies_the_model_protocol(name):
    assert isinstance(build_model(name, load_robot("kr10-paper"), payload_kg=10.0), IdentificationModel)


@pytest.mark.parametrize("name", [n for n, m in METHODS.items() if isinstance(m.identifier, Swarm)])
def test_every_operator_of_a_registered_swarm_satisfies_its_slot_protocol(name):
    config = METHODS[name].identifier.config
    for slot, protocol in SLOTS.items():
        value = getattr(config, slot)
        assert value is None or isinstance(value, protocol), (slot, value)


def test_each_operator_class_fits_exactly_the_slot_it_is_written_for():
    """A protocol that every object satisfied would check nothing: each operator fits one slot, SolutionArchive (a helper) and ArchivePhase (a closing phase of Swarm, not a slot) none."""
    fits = {}
    for cls in vars(operators).values():
        if isinstance(cls, type) and cls.__module__ == operators.__name__:
            fits[cls.__name__] = [slot for slot, protocol in SLOTS.items() if isinstance(cls(), protocol)]
    assert fits == {
        "ConstantInertia": ["inertia"], "LinearInertia": ["inertia"], "PheromoneTrail": ["pheromone"],
        "PheromoneStep": ["refine"], "ArchiveStep": ["refine"], "ArchiveKernelStep": ["refine"],
        "MultiplicativePerturbation": ["perturb"], "ArchiveSampling": ["perturb"], "BreedingCrossover": ["perturb"],
        "ArchiveKernelSampling": ["perturb"], "SolutionArchive": [], "ArchivePhase": [],
    }


# ---------------------------------------------------------------- identifier objects in calibrate()


@dataclass(frozen=True)
class RandomSearch:
    """Uniform random search in the box: the best of ``samples`` points, one history row."""

    samples: int = 300
    name: str = "random-search"

    def minimum_budget(self, n_free: int) -> int:
        return 1

    def planned_iterations(self, budget, n_free):
        return 1

    def solve(self, problem, *, rng, callback=None, method="random-search", budget=None) -> Result:
        k = self.samples if budget is None else min(self.samples, budget)
        x = rng.uniform(problem.free_lower, problem.free_upper, (k, problem.n_free))
        f = problem.fitness(x)
        best = int(np.argmin(f))
        recorder = HistoryRecorder(callback)
        recorder.record(float(f[best]), float(f.mean()), x=problem.full(x[best]), nfev=k)
        return Result(method, problem.full(x[best]), float(f[best]), k, 1, StopReason.MAX_EVALUATIONS, recorder.history(), {"samples": k}, problem.free.copy())


@dataclass(frozen=True)
class ScipyTrf:
    """scipy's trust-region least squares on every free parameter (a local method: no polish for the covariance)."""

    family: str = "local"

    def minimum_budget(self, n_free: int) -> int:
        return 0

    def planned_iterations(self, budget, n_free):
        return None

    def solve(self, problem, *, rng, callback=None, method="trf", budget=None) -> Result:
        from scipy.optimize import least_squares

        sol = least_squares(lambda z: problem.residuals(problem.full(z)), np.zeros(problem.n_free), method="trf", xtol=1e-12, ftol=1e-12)
        x = problem.full(sol.x)
        fun = float(problem.position_errors(x).sum())
        recorder = HistoryRecorder(callback)
        recorder.record(fun, fun, x=x, nfev=sol.nfev)
        return Result(method, x, fun, int(sol.nfev), 1, StopReason.CONVERGED, recorder.history(), {}, problem.free.copy())


@pytest.fixture(scope="module")
def case():
    return load_robot("kr10-paper"), read_dataset(DATA / "table2-n20.csv"), read_dataset(DATA / "table2-n20-val.csv")


def test_a_custom_identifier_gives_a_calibration_recorded_under_its_name(case):
    robot, data, held_out = case
    cal = calibrate(robot, data, method=RandomSearch(), seed=3, validation=held_out)
    assert cal.result.method == cal.record.method == "random-search"
    # the identifier got the seeded generator calibrate() makes: the same 300 draws, scored independently
    problem = Problem.from_dataset(robot, data)
    draws = np.random.default_rng(3).uniform(problem.free_lower, problem.free_upper, (300, problem.n_free))
    assert cal.result.fun == float(problem.fitness(draws).min())
    assert np.array_equal(cal.x, problem.full(draws[int(np.argmin(problem.fitness(draws)))]))
    assert [cal.parameters[n] for n in problem.names] == cal.x.tolist()
    assert np.isfinite(cal.validation.mean_mm) and cal.validation.mean_mm > 0
    # family "global" by default: the covariance is evaluated at a polish, and the note names the method
    assert "evaluated_at" in cal.record.uncertainty
    assert any("polish of random-search's answer" in note for note in cal.uncertainty.notes)


def test_a_custom_local_identifier_reaches_the_noise_free_optimum_without_a_polish(case):
    robot, data, held_out = case
    cal = calibrate(robot, data, method=ScipyTrf(), validation=held_out)
    assert cal.record.method == "ScipyTrf"  # no name attribute: the class name
    assert cal.result.fun < 1e-6  # noise-free data: the model fits exactly
    assert cal.validation.mean_mm < 1e-5  # and predicts held-out poses exactly
    assert "evaluated_at" not in cal.record.uncertainty  # family "local": its answer is a least-squares optimum


def test_an_object_that_is_no_identifier_is_refused_naming_what_it_lacks(case):
    robot, data, _ = case

    class SolveOnly:
        def solve(self, problem, *, rng, callback=None, method="x", budget=None):
            raise AssertionError("never called")

    with pytest.raises(TypeError, match=r"object has no solve, planned_iterations, minimum_budget"):
        calibrate(robot, data, method=object())
    with pytest.raises(TypeError, match=r"SolveOnly has no planned_iterations, minimum_budget$"):
        calibrate(robot, data, method=SolveOnly())


def test_an_identifier_named_like_a_registered_method_or_of_an_unknown_family_is_refused():
    with pytest.raises(ValueError, match="registered method's name"):
        resolve_method(RandomSearch(name="pso-aco"))

    @dataclass(frozen=True)
    class Odd(RandomSearch):
        family: str = "exotic"

    with pytest.raises(ValueError, match="family 'exotic'"):
        resolve_method(Odd())


def test_the_registry_refuses_an_entry_whose_identifier_lacks_a_member():
    with pytest.raises(TypeError, match="has no solve"):
        Method("broken", object(), "an entry that cannot run", "global")
