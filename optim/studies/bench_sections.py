"""``calsim bench``'s sections: name -> the library function that measures it, and the helpers they share.

A section is a function ``(repeats: int, **hooks) -> dict`` of JSON-ready figures (docs/bench.json
holds one run of all of them). Sections are imported only when they run: the ``study`` section
starts the study engine, ``scaling`` simulates, ``kinematics`` compiles the kernels.

The one hook: ``run_command(args)`` runs a ``calsim`` command inside this process, given by the
command line (the ``recording`` section times ``calsim run`` in-process; the library does not
import the command line).
"""

from __future__ import annotations

import importlib
import os
import time
from typing import Callable

import numpy as np

# section -> "module:function" in calsim.optim.studies, in the order `calsim bench` runs them
SECTIONS = {
    "kinematics": "bench_kinematics:bench_kinematics",
    "identifiers": "bench_identifiers:bench_identifiers",
    "models": "bench_models:bench_models",
    "recording": "bench_commands:bench_recording",
    "study": "bench:bench_study",
    "startup": "bench_commands:bench_startup",
    "scaling": "bench_scaling:bench_scaling",
    "real": "bench_real:bench_real",
}
HOOKS = {"recording": ("run_command",)}  # sections that take hooks from the caller


def section(name: str) -> Callable[..., dict]:
    """The function that measures section ``name`` (imported now)."""
    module, function = SECTIONS[name].split(":")
    return getattr(importlib.import_module(f"{__package__}.{module}"), function)


def run_section(name: str, repeats: int, **hooks) -> dict:
    """Measure section ``name`` with ``repeats`` timed repetitions per figure; ``hooks``: those it takes (HOOKS)."""
    return section(name)(repeats, **{k: hooks[k] for k in HOOKS.get(name, ())})


def median_seconds(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()``, s, over ``repeats`` calls after one untimed warm-up (JIT, caches)."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def load_average() -> float:
    """The machine's 1-minute load average (reported beside figures that other processes disturb)."""
    return os.getloadavg()[0]


def seed_problem():
    """The seed's case: kr10-paper, Table-2 errors, 20 noise-free poses; (robot, dataset, dh problem)."""
    from calsim.models.error_sets import make_error_table
    from calsim.models.robot import load_robot
    from calsim.optim.problem import Problem
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    robot = load_robot("kr10-paper")
    data = simulate(robot, make_error_table("table2", 6), 20, noise=IsotropicNoise(0.0), seed=0)
    return robot, data, Problem.from_dataset(robot, data)
