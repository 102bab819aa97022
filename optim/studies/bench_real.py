"""``calsim bench`` section ``real``: the UR10 laser-tracker campaign (issue 28) at full size.

Three figures, each the median of interleaved runs (the machine is shared; docs/budgets.md, "Scale"):

- ``calibrate_a``: ``calsim calibrate`` of session A (11,911 poses) with the richest model the
  checks accept on its positions (RICHEST_A, ``--estimate base,tool``, LM), end to end as a user
  runs it: a fresh ``python -m calsim.cli.main`` process, start-up, reading, checks, LM,
  uncertainty, misfit, minimum-norm export and the files written. Wall and CPU (user + system)
  seconds of the child, from the operating system (``os.wait4``).
- ``scipy_a``: the same model on the same data from the same start (x = 0, the nominal arm and the
  prior registration), fitted by scipy's ``least_squares`` as a plain user would: the model's own
  residual function (``Problem.residuals``) over every free parameter, scipy's defaults (``trf``,
  a ``2-point`` finite-difference Jacobian, tolerances 1e-8). Timed in this process around the
  call alone: the problem is built before, so it is charged nothing of what ``calibrate_a``
  includes (start-up, reading, checks, uncertainty, export), and the ratio is the conservative
  one. A run longer than CAP_FACTOR times the round's ``calibrate_a`` is stopped there (scipy's
  ``callback``): ``scipy_a.stopped`` is then true, its RMS is where it stood, and the ratio is a
  lower bound. Beside it ``lm_a``: calsim's own LM on the same built problem (its identifiable basis, the
  analytic Jacobian), the like-for-like solve; and each run's RMS, to show they reach the same fit.
- ``auto_b``: ``calsim calibrate --model auto`` of session B (1,495 poses), end to end (the
  12-model cross-validation, then the winner's fit and export).

The data: ``data/real/ipa-ur10/`` of this repository (issue 28, item 1: the upstream layout,
``Series_A/``, ``Series_B/``, ``nominal/ur10_robot.urdf``), or the folder CALSIM_UR10_DATA names.
The files are ``;``-separated with decimal commas; a copy with ``,`` and ``.`` (the same numbers,
character for character) is written to a temporary folder with the URDF and the licence files,
so the section runs whether or not the reader takes the upstream format as it is.

RICHEST_A is a constant: when a model modifier joins (``+harmonics``, ``+thermal``), the figure
is that model's by changing the name here (the section passes it to ``--model`` as it is).
Session A's positions do not separate the compliance of joint 4 from the geometry (rank 27 of 28
with joints 2-4) nor the lumped ``+gravity`` basis (49 of 53), so the richest model they accept
is ``joint-frames+compliance`` on joints 2 and 3.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .bench_sections import load_average

DATA_ENV = "CALSIM_UR10_DATA"
SHIPPED = Path(__file__).resolve().parents[2] / "data" / "real" / "ipa-ur10"
SESSION_A = "Series_A/measurements_grid.csv"
SESSION_B = "Series_B/measurements_joint_configurations.csv"
URDF = "nominal/ur10_robot.urdf"
LICENCES = ("LICENSE.md", "nominal/LICENSE_ur_description")
RICHEST_A = "joint-frames+compliance"
COMPLIANCE_JOINTS_A = "2,3"
COLUMNS = ("--tip-link", "tool0", "--point-columns", "measurement_x,measurement_y,measurement_z", "--units", "mm", "--angle-units", "rad")
TARGET_A_S, TARGET_RATIO, TARGET_B_S = 10.0, 10.0, 60.0  # issue 28, item 7
CAP_FACTOR = 15.0  # the scipy run is stopped past this many times the round's calibrate: its ratio is then "at least"


def data_folder() -> Path:
    """The campaign's folder: CALSIM_UR10_DATA, else the shipped data/real/ipa-ur10/."""
    folder = Path(os.environ.get(DATA_ENV) or SHIPPED)
    if not (folder / SESSION_A).is_file():
        raise FileNotFoundError(f"bench real: no {SESSION_A} under {folder}; set {DATA_ENV} to the UR10 campaign's folder")
    return folder


def plain_copy(source: Path, target: Path) -> Path:
    """``source`` (``;``-separated, decimal commas) written to ``target`` with ``,`` and ``.``: the same digits."""
    text = source.read_text()
    if ";" in text.partition("\n")[0]:
        text = text.replace(",", ".").replace(";", ",")
    target.write_text(text)
    return target


def _stage(folder: Path, into: Path) -> dict[str, Path]:
    into.mkdir(parents=True, exist_ok=True)
    for name in (URDF, *LICENCES):
        if (folder / name).is_file():
            shutil.copy(folder / name, into / Path(name).name)  # the licences travel with the copy
    return {"A": plain_copy(folder / SESSION_A, into / "A.csv"), "B": plain_copy(folder / SESSION_B, into / "B.csv"), "urdf": into / Path(URDF).name}


def calibrate_args(files: dict[str, Path], session: str, out: Path) -> list[str]:
    """The ``calsim calibrate`` arguments of a figure: session A with RICHEST_A, or B with ``--model auto``."""
    model = ["--model", RICHEST_A, "--compliance-joints", COMPLIANCE_JOINTS_A, "--method", "lm"] if session == "A" else ["--model", "auto"]
    return ["calibrate", str(files[session]), "--robot", str(files["urdf"]), *COLUMNS, "--estimate", "base,tool", *model, "--quiet", "--out", str(out)]


def _process_seconds(args: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of ``python -m calsim.cli.main ARGS`` in a fresh process (CPU: user + system, the child's own)."""
    start = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-m", "calsim.cli.main", *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    err = child.stderr.read().decode(errors="replace") if child.stderr else ""
    child.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"bench real: calsim {' '.join(args[:2])} failed: {err.strip()[-400:]}")
    return wall, usage.ru_utime + usage.ru_stime


def session_a_problem(files: dict[str, Path]):
    """The identification problem ``calibrate_a`` solves, built by the library: (problem, robot, dataset)."""
    from calsim.models.columns import Columns
    from calsim.models.dataset import read_dataset
    from calsim.models.robot import load_robot
    from calsim.models.robot_refs import robot_ref
    from calsim.optim.idmodels import build_model
    from calsim.optim.problem import Problem

    robot = load_robot(robot_ref(str(files["urdf"]), "tool0"))
    columns = Columns.parse(None, COLUMNS[3], "mm", "rad")
    data = read_dataset(files["A"], robot=robot, columns=columns)
    joints = tuple(int(j) for j in COMPLIANCE_JOINTS_A.split(","))
    model = build_model(RICHEST_A, robot, meta=data.meta, compliance_joints=joints)
    return Problem.from_dataset(robot, data, estimate=("base", "tool"), model=model), robot, data


def scipy_plain(problem, cap_s: float = np.inf):
    """scipy's ``least_squares`` with its defaults on the model's residuals, every free parameter, from x = 0.

    (x, residual evaluations, stopped): past ``cap_s`` seconds the run is stopped at its current
    iterate (scipy's ``callback``), so a figure then says "at least" (``scipy_a.stopped``)."""
    from scipy.optimize import least_squares

    free = np.flatnonzero(problem.free)
    x = np.zeros(problem.n_params)
    start, stopped = time.perf_counter(), [False]

    def residuals(z):
        x[free] = z
        return problem.residuals(x)

    def give_up(intermediate_result):
        if time.perf_counter() - start > cap_s:
            stopped[0] = True
            raise StopIteration

    sol = least_squares(residuals, np.zeros(free.size), callback=give_up)
    x[free] = sol.x
    return x, int(sol.nfev), stopped[0]


def _rms(problem, x) -> float:
    return float(np.sqrt(np.mean(np.sum(problem.residuals(x).reshape(-1, 3) ** 2, axis=1))))


def _median(values) -> float:
    return float(np.median(values))


def bench_real(repeats: int, runs: int | None = None) -> dict:
    """The section's figures (module docstring); ``runs``: interleaved rounds (default min(repeats, 3))."""
    from calsim.models.threads import single_blas_thread
    from calsim.optim.local import LevenbergMarquardt

    runs = max(1, min(repeats, 3)) if runs is None else runs
    load_start = load_average()
    with tempfile.TemporaryDirectory(prefix="calsim-bench-real-") as tmp:
        tmp = Path(tmp)
        files = _stage(data_folder(), tmp / "data")
        problem, _, _ = session_a_problem(files)
        times = {k: [] for k in ("a_wall", "a_cpu", "b_wall", "b_cpu", "scipy_wall", "scipy_cpu", "lm_wall", "lm_cpu")}
        fits = {}
        _process_seconds(calibrate_args(files, "A", tmp / "warm.json"))  # numba's cache and the OS's file cache, untimed
        for k in range(runs):  # interleaved: every figure of a round sees the same load
            for key, args in (("a", calibrate_args(files, "A", tmp / f"a{k}.json")), ("b", calibrate_args(files, "B", tmp / f"b{k}.json"))):
                wall, cpu = _process_seconds(args)
                times[f"{key}_wall"].append(wall)
                times[f"{key}_cpu"].append(cpu)
            cap = CAP_FACTOR * times["a_wall"][-1]  # under the same load as this round's calibrate
            for key, solve in (("scipy", lambda: scipy_plain(problem, cap)), ("lm", lambda: _calsim_lm(problem, LevenbergMarquardt(), single_blas_thread))):
                wall0, cpu0 = time.perf_counter(), time.process_time()
                x, nfev, stopped = solve()
                times[f"{key}_wall"].append(time.perf_counter() - wall0)
                times[f"{key}_cpu"].append(time.process_time() - cpu0)
                fits[key] = {"rms_mm": _rms(problem, x), "nfev": nfev, "stopped": fits.get(key, {}).get("stopped", False) or stopped}
        ratios = [s / a for s, a in zip(times["scipy_wall"], times["a_wall"])]
        ratios_cpu = [s / a for s, a in zip(times["scipy_cpu"], times["a_cpu"])]
        med = {k: _median(v) for k, v in times.items()}
        return {
            "case": (f"UR10 laser tracker, session A {problem.n_poses} poses, {RICHEST_A} (joints {COMPLIANCE_JOINTS_A}) + base,tool, "
                     f"{problem.n_params} parameters; session B {_rows(files['B'])} poses, --model auto"),
            "runs": runs,
            "calibrate_a_median_s": med["a_wall"], "calibrate_a_cpu_median_s": med["a_cpu"],
            "scipy_a_median_s": med["scipy_wall"], "scipy_a_cpu_median_s": med["scipy_cpu"],
            "scipy_a": {**fits["scipy"], "how": "least_squares defaults (trf, 2-point finite differences, tol 1e-8), every free parameter, x0 = 0"},
            "lm_a_median_s": med["lm_wall"], "lm_a_cpu_median_s": med["lm_cpu"],
            "lm_a": {**fits["lm"], "how": "calsim's LevenbergMarquardt on the same built problem (identifiable basis, analytic Jacobian)"},
            "scipy_vs_calibrate_a": _median(ratios), "scipy_vs_calibrate_a_cpu": _median(ratios_cpu),
            "scipy_vs_lm_a": _median([s / a for s, a in zip(times["scipy_wall"], times["lm_wall"])]),
            "auto_b_median_s": med["b_wall"], "auto_b_cpu_median_s": med["b_cpu"],
            "targets": {"calibrate_a_s": TARGET_A_S, "scipy_ratio": TARGET_RATIO, "auto_b_s": TARGET_B_S},
            "all_s": {k: [round(v, 3) for v in vals] for k, vals in times.items()},
            "load_average_1min_at_start_end": [load_start, load_average()],
        }


def _calsim_lm(problem, lm, single_blas_thread):
    from calsim.optim import local

    local._BASES.pop(problem, None)  # the identifiable basis analysed in every run, as in a fresh calibration
    with single_blas_thread():
        result = lm.solve(problem)
    return result.x, result.nfev, False


def _rows(path: Path) -> int:
    with open(path) as f:
        return sum(1 for line in f if line.strip()) - 1
