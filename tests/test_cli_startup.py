"""Start-up: `calsim --help` imports none of the heavy libraries; signature defaults equal the library's."""

import subprocess
import sys

import numpy as np
import pytest

from calsim.cli import defaults

HEAVY = ("rerun", "scipy", "mujoco", "numba")


def imported_names(*args: str) -> set[str]:
    """Full names of every module a fresh `python -X importtime -m calsim.cli.main ARGS` imports."""
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "calsim.cli.main", *args], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")}
    assert "calsim.cli.app" in names  # the trace is really there
    return names


def imported_modules(*args: str) -> set[str]:
    """Top-level names of every module ``calsim ARGS`` imports."""
    return {n.split(".")[0] for n in imported_names(*args)}


@pytest.mark.parametrize("args", [("--help",), ("run", "--help"), ("study", "--help"), ("compare", "--help")])
def test_help_imports_no_heavy_library(args):
    heavy = sorted(set(HEAVY) & imported_modules(*args))
    assert not heavy, f"calsim {' '.join(args)} imports {heavy}"


# engine modules the help must not load: the identification models (numba kernels), the exports
# (MJCF / URDF writers), the world and the outlier model are imported by the commands that use them
ENGINE = ("calsim.optim", "calsim.cli.exports", "calsim.cli.output", "calsim.models.world", "calsim.sim.outliers", "calsim.sim.campaign")
# ... except the plain values the option defaults come from (cli/defaults.py) and the packages that hold them
DEFAULTS_MODULES = {"calsim.optim", "calsim.optim.defaults", "calsim.optim.budget", "calsim.optim.studies", "calsim.optim.studies.folder", "calsim.sim", "calsim.sim.defaults"}


@pytest.mark.parametrize("args", [("--help",), ("calibrate", "--help"), ("models", "--help"), ("identifiability", "--help"), ("bench", "--help"), ("poses-evaluate", "--help")])
def test_help_imports_no_engine_module(args):
    loaded = sorted(n for n in imported_names(*args) if n.startswith(ENGINE) and n not in DEFAULTS_MODULES)
    assert not loaded, f"calsim {' '.join(args)} imports {loaded}"


def test_the_defaults_of_the_signatures_load_no_engine():
    """What the help may load for its defaults (DEFAULTS_MODULES) stays cheap: no other calsim module, no heavy library."""
    code = "import sys; import calsim.cli.defaults; print(' '.join(sorted(sys.modules)))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    loaded = set(proc.stdout.split())
    assert not set(HEAVY) & {n.split(".")[0] for n in loaded}
    assert {n for n in loaded if n.startswith(("calsim.optim", "calsim.sim"))} <= DEFAULTS_MODULES


def test_signature_defaults_are_the_library_values():
    """cli/defaults.py holds no copies: every default is the library's own object."""
    from calsim.models.error_sets import DEFAULT_ERROR_SEED
    from calsim.optim.budget import DEFAULT_BUDGET
    from calsim.optim.idmodels import DEFAULT_MODEL
    from calsim.optim.pose_selection import CRITERIA
    from calsim.optim.registry import DEFAULT_METHOD
    from calsim.optim.studies.results import STUDY_FILE
    from calsim.sim.campaign import DEFAULT_POOL
    from calsim.sim.poses import DEFAULT_MARGIN_DEG

    assert defaults.DEFAULT_METHOD is DEFAULT_METHOD and defaults.DEFAULT_MODEL is DEFAULT_MODEL
    assert defaults.DEFAULT_BUDGET is DEFAULT_BUDGET and defaults.DEFAULT_ERROR_SEED is DEFAULT_ERROR_SEED
    assert defaults.DEFAULT_MARGIN_DEG is DEFAULT_MARGIN_DEG and defaults.DEFAULT_POOL is DEFAULT_POOL
    assert defaults.POSE_CRITERIA == tuple(CRITERIA) and defaults.STUDY_FILE is STUDY_FILE
    assert (DEFAULT_METHOD, DEFAULT_MODEL, DEFAULT_BUDGET, DEFAULT_MARGIN_DEG, DEFAULT_POOL, DEFAULT_ERROR_SEED) == ("pso-aco", "dh", 40_000, 5.0, 2000, 0)


def test_interval_factor_is_the_student_t_quantile():
    from scipy.stats import t as student_t

    from calsim.optim.uncertainty import LEVEL, Uncertainty

    def factor(dof, estimated=True):
        empty = np.zeros(0)
        return Uncertainty((), empty, empty, np.zeros((0, 0)), 0.01, estimated, dof, 3 * dof, ()).t_factor

    for dof in (1, 5, 14, 57):
        assert factor(dof) == student_t.ppf(0.5 + LEVEL / 2, dof)
    assert factor(5, estimated=False) == student_t.ppf(0.5 + LEVEL / 2, np.inf)


def test_run_without_recording_imports_neither_rerun_nor_scipy_stats(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "calsim.cli.main", "run", "--no-record", "--quiet", "--out", str(tmp_path / "r")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = {line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")}
    assert "calsim.sim.campaign" in names  # it did run
    assert not {"rerun", "scipy.stats", "scipy.optimize"} & names


def test_each_command_is_looked_up_in_the_module_that_defines_it():
    from calsim.cli import main as cli_main
    from calsim.cli.app import app

    cli_main._register_commands(["--help"])  # every module
    defined = {(c.name or c.callback.__name__.replace("_", "-")): c.callback.__module__.rsplit(".", 1)[-1] for c in app.registered_commands}
    assert set(cli_main.COMMAND_MODULES) == set(defined)  # every command is in the table, so none loads all modules
    assert {name: defined[name] for name in cli_main.COMMAND_MODULES} == cli_main.COMMAND_MODULES
    assert set(defined.values()) == set(cli_main.ALL_MODULES)


def test_a_single_command_module_still_runs_as_a_subcommand(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "calsim.cli.main", "view", str(tmp_path / "none.rrd")], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.strip() == f"calsim: error: no such recording: {tmp_path / 'none.rrd'}"


def test_bare_calsim_prints_the_help_and_exits_2_like_typer():
    """Issue 17, defect 15: the help, then an UnboundLocalError traceback; now typer's own behaviour."""
    proc = subprocess.run([sys.executable, "-m", "calsim.cli.main"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Usage: " in proc.stdout and "simulate" in proc.stdout  # where typer's rich help goes
    assert "Traceback" not in proc.stderr + proc.stdout and proc.stderr.strip() == ""


def test_version_prints_the_installed_version():
    from importlib.metadata import version

    proc = subprocess.run([sys.executable, "-m", "calsim.cli.main", "--version"], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stdout == f"calsim {version('calsim')}\n"
    assert not set(HEAVY) & imported_modules("--version")
