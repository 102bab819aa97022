"""The compare engine behind ``calsim compare``: the seed's Table 3 on one dataset.

Every method runs over repeated seeded runs on the same problem and, by default, the same
budget of fitness evaluations (optim/budget.py); the summary gives mean / std / best / worst of
eq. (1), held-out errors, wall time, evaluations used, the convergence milestones (evaluations
until the best eq. (1) first reached 1 mm and 0.1 mm) per method, and pairwise Wilcoxon
rank-sum tests of the final fitness.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy.stats import ranksums

from calsim.models.error_sets import make_error_table
from calsim.optim.budget import DEFAULT_BUDGET
from calsim.optim.calibration import identify
from calsim.optim.metrics import position_errors, truth_errors
from calsim.optim.problem import Problem
from calsim.optim.records import ComparisonRecord, MethodSummary, Milestone, RankSum, milestone_key
from calsim.optim.result import Result
from calsim.sim.noise import IsotropicNoise
from calsim.sim.campaign import simulate

SEED_TABLE3 = {"pso": 5.39, "wpso": 4.02, "bpso": 4.58, "pso-aco": 3.12}  # the seed's "average adaptation"
MILESTONES_MM = (1.0, 0.1)  # eq. (1) levels whose first crossing is reported, mm


def evaluations_to_reach(history, level_mm: float) -> int | None:
    """Cumulative evaluations at the first history entry whose best eq. (1) is <= level_mm; None if never (or no count)."""
    if history.nfev is None:
        return None
    hit = np.flatnonzero(np.asarray(history.best) <= level_mm)
    return int(history.nfev[hit[0]]) if hit.size else None


def milestones(results) -> dict:
    """Per level: median evaluations over the runs that reached it (None if none did) and how many reached it."""
    out = {}
    for m in milestone_marks(results):
        key = milestone_key(m.level_mm)
        out[f"evals_to_{key}_median"] = m.evals_median
        out[f"runs_to_{key}"] = m.runs_reached
    return out


def milestone_marks(results) -> tuple[Milestone, ...]:
    """Per level of MILESTONES_MM: median evaluations over the runs that reached it and how many did."""
    marks = []
    for level in MILESTONES_MM:
        reached = [n for n in (evaluations_to_reach(r.history, level) for r in results) if n is not None]
        marks.append(Milestone(level, float(np.median(reached)) if reached else None, len(reached)))
    return tuple(marks)


@dataclass(frozen=True, eq=False)
class MethodRun:
    """One seeded run of a method in a comparison: its Result and its mean held-out errors, mm (None without held-out data)."""

    seed: int
    result: Result
    val_mean: float | None
    truth_mean: float | None
    val_rms: float | None = None  # root mean square of the held-out errors, mm (None without held-out data)


def seed_case(robot):
    """The seed's Table-2 case as shipped in data/: 20 noise-free poses (seed 0), 200 held out (seed 1)."""
    table = make_error_table("table2", robot.n_joints)
    meta = {"error_set": "table2"}
    return (
        simulate(robot, table, 20, noise=IsotropicNoise(0.0), seed=0, extra_meta=meta),
        simulate(robot, table, 200, noise=IsotropicNoise(0.0), seed=1, extra_meta=meta),
    )


def compare_methods(robot, dataset, validation, names, runs, base_seed, *, progress=None, on_run=None, budget=DEFAULT_BUDGET,
                    estimate: tuple[str, ...] = (), fix=None, free=None, bounds=None):
    """Run each method `runs` times (seeds base_seed .. base_seed + runs - 1). Returns (summaries, {method: (MethodRun, ...)}).

    ``budget``: fitness evaluations every global method may spend; None: their configured iterations.
    ``progress(name, run)`` may return an iteration callback for that run (a progress bar);
    ``on_run(name, run, result)`` is called after each run. ``estimate`` / ``fix`` / ``free`` /
    ``bounds``: the problem's frame blocks, held and searched parameters and search box, as for
    ``Problem.from_dataset``; with frame blocks the held-out poses are scored through the same
    frames (``Problem.for_dataset``: the fitted base and tool, the prior registration of the fit).
    """
    problem = Problem.from_dataset(robot, dataset, estimate=tuple(estimate), fix=fix, free=free, bounds=bounds)
    held_out = problem.for_dataset(validation) if validation is not None and problem.frames.n_extra else None
    raw = {}
    for name in names:
        raw[name] = []
        for r in range(runs):
            seed = base_seed + r
            res = identify(problem, name, seed, None if progress is None else progress(name, r), budget)
            if held_out is not None:  # the measurement frame is the fit's, not the robot base (no truth: real data)
                val, truth = held_out.position_errors(res.x), None
            else:
                val = position_errors(robot, res.x, validation) if validation is not None else None
                truth = truth_errors(robot, res.x, validation) if validation is not None else None
            raw[name].append(MethodRun(seed, res, None if val is None else float(val.mean()), None if truth is None else float(truth.mean()),
                                       None if val is None else float(np.sqrt(np.mean(val**2)))))
            if on_run is not None:
                on_run(name, r, res)
    raw = {name: tuple(done) for name, done in raw.items()}
    return summarise(raw), raw


def summarise(raw: dict) -> tuple[MethodSummary, ...]:
    """One MethodSummary per method of ``raw`` ({method: (MethodRun, ...)})."""
    rows = []
    for name, runs in raw.items():
        f = np.array([r.result.fun for r in runs])
        val = [r.val_mean for r in runs if r.val_mean is not None]
        truth = [r.truth_mean for r in runs if r.truth_mean is not None]
        rows.append(MethodSummary(
            method=name, runs=len(runs), fitness_mean=float(f.mean()), fitness_std=float(f.std(ddof=1)) if len(f) > 1 else 0.0,
            fitness_best=float(f.min()), fitness_worst=float(f.max()),
            validation_mean_mm=float(np.mean(val)) if val else None, validation_truth_mean_mm=float(np.mean(truth)) if truth else None,
            wall_s_median=float(np.median([r.result.wall_s for r in runs])), nfev_median=int(np.median([r.result.nfev for r in runs])),
            nfev_max=int(max(r.result.nfev for r in runs)), milestones=milestone_marks([r.result for r in runs]),
            seed_table3=SEED_TABLE3.get(name), fitness_runs=tuple(f.tolist()),
        ))
    return tuple(rows)


def pairwise_ranksums(raw: dict) -> tuple[RankSum, ...]:
    """Wilcoxon rank-sum test of final eq.-(1) fitness between every pair of methods (two-sided)."""
    out = []
    for a, b in combinations(raw, 2):
        fa = [r.result.fun for r in raw[a]]
        fb = [r.result.fun for r in raw[b]]
        stat, p = ranksums(fa, fb)
        out.append(RankSum(a, b, float(stat), float(p), a if np.median(fa) < np.median(fb) else b))
    return tuple(out)


def fmt(v, digits=4):
    return "-" if v is None else f"{v:.{digits}g}"


def budget_text(budget) -> str:
    return "the configured iterations (the paper's 200 x 200 reading)" if budget is None else f"{budget} fitness evaluations per run"


def milestone_text(row: MethodSummary, level_mm: float) -> str:
    """'9,500 (6/6)': median evaluations to reach the level over the runs that did, and how many did."""
    m = row.milestone(level_mm)
    return f"{'-' if m.evals_median is None else f'{m.evals_median:.0f}'} ({m.runs_reached}/{row.runs})"


def markdown(rows, tests, title, budget=DEFAULT_BUDGET) -> str:
    """compare.md: the summaries (MethodSummary) and the rank-sum tests (RankSum) as tables."""
    levels = " | ".join(f"evals to {level:g} mm" for level in MILESTONES_MM)
    header = f"| method | runs | mean eq.(1) mm | std | best | worst | validation mean mm | validation vs truth mm | median wall s | median nfev | max nfev | {levels} | seed's Table 3 |"
    lines = [f"# {title}", "", f"Budget: {budget_text(budget)}.", "", header, "|" + " --- |" * (12 + len(MILESTONES_MM))]
    for r in rows:
        marks = " | ".join(milestone_text(r, level) for level in MILESTONES_MM)
        lines.append(
            f"| {r.method} | {r.runs} | {fmt(r.fitness_mean)} | {fmt(r.fitness_std)} | {fmt(r.fitness_best)} | "
            f"{fmt(r.fitness_worst)} | {fmt(r.validation_mean_mm)} | {fmt(r.validation_truth_mean_mm)} | {fmt(r.wall_s_median, 3)} | "
            f"{r.nfev_median} | {r.nfev_max} | {marks} | {fmt(r.seed_table3)} |"
        )
    lines += [
        "",
        "evals to L mm: median cumulative fitness evaluations at which the best eq. (1) first reached L mm, over the runs "
        "that reached it (in brackets: how many did). LM counts residual-vector and Jacobian evaluations.",
    ]
    lines += ["", "Pairwise Wilcoxon rank-sum tests on final eq.-(1) fitness (two-sided):", "", "| a | b | statistic | p | lower median |", "| --- | --- | --- | --- | --- |"]
    for t in tests:
        lines.append(f"| {t.a} | {t.b} | {t.statistic:.3f} | {t.p_value:.3g} | {t.lower} |")
    return "\n".join(lines) + "\n"


def csv_text(rows) -> str:
    """compare.csv: one row per MethodSummary, its JSON fields without ``fitness_runs``."""
    docs = [r.to_json() for r in rows]
    buf = io.StringIO()
    keys = [k for k in docs[0] if k != "fitness_runs"]
    writer = csv.DictWriter(buf, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(docs)
    return buf.getvalue()


@dataclass(frozen=True, eq=False)
class Comparison:
    """What ``compare`` returns: one summary per method, the rank-sum tests, every run (optim/records.py)."""

    rows: tuple[MethodSummary, ...]  # per method: fitness mean/std/best/worst (eq. 1, mm), validation, wall, nfev, milestones
    ranksums: tuple[RankSum, ...]  # pairwise Wilcoxon rank-sum tests of the final fitness
    runs: dict[str, tuple[MethodRun, ...]]  # method -> its runs in seed order
    budget: int | None = DEFAULT_BUDGET  # fitness evaluations per run of a global method; None: configured iterations

    def markdown(self, title: str = "calsim compare") -> str:
        return markdown(self.rows, self.ranksums, title, self.budget)

    def csv(self) -> str:
        return csv_text(self.rows)

    def record(self, title: str = "calsim compare") -> ComparisonRecord:
        """What compare.json serialises (the runs' Results are not in it)."""
        n = self.rows[0].runs if self.rows else 0
        return ComparisonRecord(title, n, self.budget, self.rows, self.ranksums)


def compare(robot, dataset, *, methods=("pso", "wpso", "bpso", "pso-aco", "lm"), runs: int = 6, seed: int = 0,
            validation=None, progress=None, on_run=None, budget: int | None = DEFAULT_BUDGET,
            estimate: tuple[str, ...] = (), fix=None, free=None, bounds=None) -> Comparison:
    """Every method in ``methods`` over ``runs`` seeded runs (seeds seed .. seed + runs - 1) on ``dataset``.

    ``budget``: fitness evaluations each global method may spend per run (default 40,000, the
    seed's 200 x 200); None runs each method's configured iterations. ``progress`` / ``on_run`` /
    ``estimate`` / ``fix`` / ``free`` / ``bounds``: as ``compare_methods`` (a measured campaign in
    the tracker's frame: ``estimate=("base", "tool")``).
    """
    rows, raw = compare_methods(robot, dataset, validation, list(methods), runs, seed, progress=progress, on_run=on_run, budget=budget,
                                estimate=estimate, fix=fix, free=free, bounds=bounds)
    tests = pairwise_ranksums(raw) if len(raw) > 1 and runs > 1 else ()
    return Comparison(rows, tests, raw, budget)
