"""Swarm operators, each checked on its own."""

from types import SimpleNamespace

import numpy as np
import pytest

from calsim.optim import operators as op


def test_linear_inertia_runs_from_w_max_to_w_min():
    w = op.LinearInertia(0.8, 0.4)
    assert w(0, 199) == 0.8 and w(199, 199) == pytest.approx(0.4)
    values = [w(t, 199) for t in range(200)]
    assert np.all(np.diff(values) < 0)


def test_constant_inertia_is_constant():
    assert {op.ConstantInertia(0.6)(t, 10) for t in range(11)} == {0.6}


def test_pheromone_evaporates_each_iteration():
    trail = op.PheromoneTrail(initial=1.0, evaporation=0.1)
    assert trail.update(1.0, 0.0) == pytest.approx(0.9)
    assert trail.update(0.5, 0.0) == pytest.approx(0.45)


def test_pheromone_deposit_follows_the_success_of_perturbed_particles():
    trail = op.PheromoneTrail(initial=1.0, evaporation=0.1)
    assert trail.update(0.5, 1.0) == pytest.approx(0.55)
    assert trail.update(0.5, 0.5) == pytest.approx(0.5)  # fixed point: tau equals the success rate


def _state(rng, n=200, dims=24):
    x = rng.uniform(-1, 1, (n, dims))
    f = rng.random(n)
    return SimpleNamespace(x=x, f=f, pbest=x.copy(), pbest_f=f.copy(), gbest=x[np.argmin(f)].copy(), gbest_f=f.min())


@pytest.mark.parametrize("perturb", [op.MultiplicativePerturbation(0.2), op.ArchiveSampling(0.2), op.BreedingCrossover(0.2)])
def test_perturbation_touches_a_fraction_pm_of_distinct_particles(perturb, rng):
    state = _state(rng)
    idx, new = perturb.apply(state, 1.0, rng, np.full(24, 2.0))
    assert len(idx) == 40 and len(set(idx.tolist())) == 40
    assert new.shape == (40, 24)


def test_literal_eq3_only_scales_components_away_from_zero(rng):
    state = _state(rng)
    idx, new = op.MultiplicativePerturbation(0.2).apply(state, 0.5, rng, np.full(24, 2.0))
    ratio = new / state.x[idx]
    assert np.all(ratio >= 1.0) and np.all(ratio <= 1.5)


def test_breeding_children_lie_between_their_parents_without_noise(rng):
    state = _state(rng)
    idx, new = op.BreedingCrossover(0.2, sigma=0.0).apply(state, 1.0, rng, np.full(24, 2.0))
    half = len(idx) // 2
    p1, p2 = state.x[idx[:half]], state.x[idx[half:]]
    lo, hi = np.minimum(p1, p2), np.maximum(p1, p2)
    assert np.all(new[:half] >= lo - 1e-12) and np.all(new[:half] <= hi + 1e-12)
    np.testing.assert_allclose(new[:half] + new[half:], p1 + p2)  # crossover conserves the pair's sum


def test_pheromone_step_shrinks_as_one_over_the_iteration(rng):
    state = _state(rng)
    step = op.PheromoneStep(step_size=2.0, tries=50)
    early = np.abs(step.candidates(state, 1.0, 0, np.random.default_rng(1), None) - state.gbest).mean()
    late = np.abs(step.candidates(state, 1.0, 99, np.random.default_rng(1), None) - state.gbest).mean()
    assert late == pytest.approx(early / 100)


def test_swarm_positions_respect_the_bounds(rng):
    from calsim.models.dataset import Dataset
    from calsim.models.robot import load_robot
    from calsim.optim.problem import Problem
    from calsim.optim.registry import PSO_ACO
    from calsim.optim.swarm import run_swarm
    from dataclasses import replace

    robot = load_robot()
    q = rng.uniform(-2, 2, (10, 6))
    # measurements far outside what the bounded model can reach push particles into the walls
    data = Dataset(np.degrees(q), rng.normal(size=(10, 3)) * 1000.0)
    problem = Problem.from_dataset(robot, data)
    seen = []
    res = run_swarm(problem, replace(PSO_ACO, particles=30, iterations=20), rng=rng, callback=lambda i, b: seen.append(b))
    assert len(seen) == 20
    assert np.all(res.x >= problem.lower) and np.all(res.x <= problem.upper)


def test_solution_archive_samples_around_the_best_with_the_acor_kernel_width():
    from calsim.optim.operators import SolutionArchive

    rng = np.random.default_rng(0)
    pbest = rng.normal(0, 1, (80, 3)) * [1.0, 0.1, 0.01]
    f = rng.random(80)
    best = pbest[np.argmin(f)]
    order = np.argsort(f, kind="stable")[:50]
    # hand computation, Socha & Dorigo 2008: sigma_j = xi * sum_e |x_ej - x_lj| / (k - 1) about the best (q = 1e-4)
    sigma = 0.85 * np.abs(pbest[order] - best).sum(axis=0) / 49
    draws = SolutionArchive(rotate=False).sample(pbest, f, 20_000, np.random.default_rng(1))
    assert np.all(np.abs(draws.mean(axis=0) - best) <= 4 * sigma / np.sqrt(20_000))
    np.testing.assert_allclose(draws.std(axis=0), sigma, rtol=0.03)


def test_rotated_archive_samples_along_a_narrow_diagonal_valley():
    from calsim.optim.operators import SolutionArchive

    rng = np.random.default_rng(2)
    t = rng.normal(0, 1, 60)
    pbest = np.stack([t, t + rng.normal(0, 1e-3, 60)], axis=1)  # a valley along (1, 1)
    f = np.abs(t)
    rotated = SolutionArchive(rotate=True).sample(pbest, f, 5000, np.random.default_rng(3))
    plain = SolutionArchive(rotate=False).sample(pbest, f, 5000, np.random.default_rng(3))
    across = np.array([1.0, -1.0]) / np.sqrt(2)
    assert np.std(rotated @ across) < 0.01 * np.std(plain @ across)  # axis-aligned kernels leave the valley


@pytest.mark.slow  # 40,000 evaluations: about 0.5 s of CPU, several seconds on a loaded machine
def test_pso_acor_closes_on_the_truth_of_a_dev_case():
    # a dev case of the tuning (docs/paper-to-implementation.md): Table-2 errors, 20 other poses (seed 101),
    # noise-free, so eq. (1) is 0 at the truth; 40,000 evaluations = 70 + 322 x 124 (+ a partial iteration)
    from calsim.models.error_sets import make_error_table
    from calsim.models.robot import load_robot
    from calsim.optim.problem import Problem
    from calsim.optim.registry import PSO_ACOR, solve
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    robot = load_robot("kr10-paper")
    data = simulate(robot, make_error_table("table2", robot.n_joints), 20, noise=IsotropicNoise(0.0), seed=101)
    problem = Problem.from_dataset(robot, data)
    assert PSO_ACOR.evaluations_per_iteration() == 70 + 14 + 40
    res = solve("pso-acor", problem, rng=np.random.default_rng(0), budget=40_000)
    assert res.nfev == 40_000 and res.nit == 323
    assert res.fun < 1e-2  # tuning runs on this case: 8e-4 .. 3.7e-3 mm (the literal pso-aco: about 3 mm)
    assert res.fun == pytest.approx(float(problem.position_errors(res.x).sum()), rel=1e-12)


# ---------------------------------------------------------------- ArchivePhase (closing ACO_R phase, not registered)


def _sphere_archive(rng, k=20, dims=4):
    """A k-point archive (k, F), (k,) on the sphere sum x^2, ranked best first."""
    x = rng.normal(0, 1, (k, dims))
    f = np.sum(x**2, axis=1)
    order = np.argsort(f)
    return x[order], f[order]


def _counted_sphere():
    calls = []

    def fitness(a):
        calls.append(len(a))
        return np.sum(a**2, axis=1)

    return fitness, calls


def test_archive_phase_starts_at_its_fraction_of_the_iterations():
    assert op.ArchivePhase(fraction=0.3).start(100) == 70
    assert op.ArchivePhase(fraction=0.0).start(100) == 100
    assert op.ArchivePhase(fraction=1.0).start(100) == 0


def test_archive_phase_seeds_with_the_k_best_of_the_personal_bests_and_the_global_best():
    phase = op.ArchivePhase(archive=op.SolutionArchive(k=3))
    pbest, pbest_f = np.arange(10.0).reshape(5, 2), np.array([5.0, 1.0, 4.0, 2.0, 3.0])
    x, f = phase.seed(pbest, pbest_f, np.array([-1.0, -1.0]), 0.5)
    assert f.tolist() == [0.5, 1.0, 2.0]
    assert x.tolist() == [[-1.0, -1.0], pbest[1].tolist(), pbest[3].tolist()]


def test_archive_phase_spends_exactly_m_evaluations_and_its_best_never_gets_worse():
    rng = np.random.default_rng(4)
    x, f = _sphere_archive(rng)
    fitness, calls = _counted_sphere()
    phase = op.ArchivePhase(batches=4, archive=op.SolutionArchive(k=20))
    scale = 1.0
    for _ in range(30):
        before = f[0]
        x, f, scale, ants_f = phase.iterate(x, f, scale, 37, fitness, rng, lambda a: a)
        assert sum(calls) == 37 and len(ants_f) == 37 and len(calls) == 4  # 37 ants in groups 10, 9, 9, 9
        calls.clear()
        assert f[0] <= before and len(f) == 20 and np.all(np.diff(f) >= 0)
        np.testing.assert_allclose(f, np.sum(x**2, axis=1))  # the archive keeps each point with its own fitness


def test_archive_phase_kernels_shrink_as_it_converges_on_a_quadratic():
    rng = np.random.default_rng(5)
    x, f = _sphere_archive(rng)
    fitness, _ = _counted_sphere()
    phase = op.ArchivePhase(batches=2, archive=op.SolutionArchive(k=20))
    spread0, best0, scale = np.abs(x - x[0]).mean(), f[0], 1.0
    for _ in range(40):
        x, f, scale, _ = phase.iterate(x, f, scale, 20, fitness, rng, lambda a: a)
    spread = np.abs(x - x[0]).mean()
    assert spread < 1e-3 * spread0 and f[0] < 1e-2 * best0  # 800 ants
    # ... and faster than it closes on the optimum: the kernels end narrower than the best's distance
    # to it, what stalled the phase on the dev cases (ten ants per archive update, xi 0.85)
    assert spread < 0.1 * np.sqrt(f[0])


def test_archive_phase_success_rule_scales_the_kernels():
    rng = np.random.default_rng(6)
    x, f = _sphere_archive(rng)
    fitness, _ = _counted_sphere()
    never = lambda a: np.full(len(a), np.inf)  # noqa: E731 -- no ant ever improves: every group shrinks
    phase = op.ArchivePhase(batches=4, shrink=0.5, grow=2.0)
    _, f2, scale, _ = phase.iterate(x, f, 1.0, 8, never, rng, lambda a: a)
    assert scale == 0.5**4 and f2.tolist() == f.tolist()


def test_a_swarm_with_a_closing_archive_phase_spends_the_budget_exactly():
    from dataclasses import replace
    from pathlib import Path

    from calsim.models.dataset import read_dataset
    from calsim.models.robot import load_robot
    from calsim.optim.problem import Problem
    from calsim.optim.registry import PSO_ACOR
    from calsim.optim.swarm import Swarm

    data = read_dataset(Path(__file__).resolve().parent.parent / "data" / "table2-n20.csv")
    problem = Problem.from_dataset(load_robot("kr10-paper"), data)
    config = replace(PSO_ACOR, particles=30)  # 30 + 6 + 40 = 76 a whole iteration
    swarm = Swarm(config, finish=op.ArchivePhase(fraction=0.5))
    res = swarm.solve(problem, rng=np.random.default_rng(0), budget=3000)
    assert res.nfev == 3000 and res.nit == 40  # ceil((3000 - 30) / 76): 20 swarm iterations, 20 archive (the last partial)
    assert np.all(np.diff(res.history.best) <= 0) and res.fun == res.history.best[-1]
    assert res.fun == pytest.approx(float(problem.position_errors(res.x).sum()), rel=1e-12)
    assert "ArchivePhase(fraction=0.5" in res.config["finish"]


def test_archive_phase_refuses_settings_outside_their_range_and_seeds_the_global_best_once():
    for bad in ({"fraction": -0.1}, {"fraction": 1.5}, {"batches": 0}, {"shrink": 0.0}, {"grow": -1.0}):
        with pytest.raises(ValueError, match="ArchivePhase"):
            op.ArchivePhase(**bad)
    pbest, pbest_f = np.arange(10.0).reshape(5, 2), np.array([5.0, 1.0, 4.0, 2.0, 3.0])
    x, f = op.ArchivePhase(archive=op.SolutionArchive(k=5)).seed(pbest, pbest_f, pbest[1].copy(), 1.0)  # P_g is personal best 1
    assert f.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0] and len(np.unique(x, axis=0)) == 5


def test_a_closing_phase_keeps_the_pheromone_trace_whole():
    from dataclasses import replace
    from pathlib import Path

    from calsim.models.dataset import read_dataset
    from calsim.models.robot import load_robot
    from calsim.optim.problem import Problem
    from calsim.optim.registry import PSO_ACO
    from calsim.optim.swarm import Swarm

    data = read_dataset(Path(__file__).resolve().parent.parent / "data" / "table2-n20.csv")
    problem = Problem.from_dataset(load_robot("kr10-paper"), data)
    res = Swarm(replace(PSO_ACO, particles=30), finish=op.ArchivePhase(fraction=0.5)).solve(problem, rng=np.random.default_rng(0), budget=2000)
    tau = np.asarray(res.history.pheromone, dtype=float)
    assert len(tau) == res.nit and np.all(np.isfinite(tau))
    half = res.nit - op.ArchivePhase(fraction=0.5).start(res.nit)
    assert np.all(tau[-half:] == tau[-half])  # the trail stands still while the archive runs
