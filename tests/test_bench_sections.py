"""`calsim bench`'s sections live in the library (optim/studies/bench_sections.py); the command runs them."""

import inspect

import numpy as np

from calsim.models import kinematics
from calsim.models.robot import load_robot
from calsim.optim.studies import bench_sections
from calsim.optim.studies.bench_identifiers import FIGURES
from calsim.optim.studies.bench_kinematics import matrix_positions


def test_every_section_names_a_library_function_taking_repeats_and_its_hooks():
    for name in bench_sections.SECTIONS:
        fn = bench_sections.section(name)
        params = list(inspect.signature(fn).parameters)
        assert params[0] == "repeats", name
        assert set(bench_sections.HOOKS.get(name, ())) <= set(params), name


def test_identifier_figures_are_functions_of_the_case():
    assert FIGURES and all(list(inspect.signature(f).parameters) == ["case"] for f in FIGURES)


def test_the_matrix_baseline_computes_the_compiled_kernels_positions():
    robot = load_robot("kr10-paper")
    rng = np.random.default_rng(1)
    errors = rng.uniform(-0.05, 0.05, (5, robot.n_params))
    q = rng.uniform(robot.limits[:, 0], robot.limits[:, 1], (7, robot.n_joints))
    assert np.allclose(matrix_positions(robot, errors, q), kinematics.positions(robot, errors, q), rtol=0, atol=1e-9)


def test_the_command_imports_no_other_command_module():
    import ast
    from pathlib import Path

    import calsim.cli.bench as command

    tree = ast.parse(Path(command.__file__).read_text())
    relative = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level}
    assert relative <= {"app", "defaults", "main"}  # main: only to register the command run in-process


def test_the_scaling_child_calibrates_the_campaign_its_parent_wrote(tmp_path):
    # the child reads the CSV (no simulator in its process) and finds what calibrate finds in memory
    from calsim.models.error_sets import make_error_table
    from calsim.optim import calibrate
    from calsim.optim.studies import bench_scaling
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    bench_scaling._write_campaigns(tmp_path, (60,))
    row = bench_scaling._run(60, tmp_path, reps=1)
    robot = load_robot("kr10-paper")
    data = simulate(robot, make_error_table("table2", robot.n_joints), 60, noise=IsotropicNoise(0.01), seed=0)
    assert row["poses"] == 60 and row["peak_rss_mb"] >= row["rss_before_call_mb"] > 0
    assert row["fitness_mm"] == calibrate(robot, data, method="lm").result.fun  # the CSV keeps every digit (repr)
