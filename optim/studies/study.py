"""Run a study: every unfinished run of a study definition into its folder, resumably.

The folder holds ``study.json`` (the definition) and ``results.csv`` (one checksummed row per
finished run, appended as runs finish; results.py). Re-running the same study skips finished
runs and redoes torn or corrupt lines. Progress goes to callbacks; nothing is printed here.
"""

from __future__ import annotations

import json
import os
import signal
from dataclasses import replace
from pathlib import Path
from typing import Callable

from calsim.files import outputs

from .execution import FAULT_ENV, PoolExecutor, default_workers
from .definition import Study
from .folder import STUDY_FILE
from .records import RunRow, StudyOutcome
from .results import ResultsFile, check_folder, columns_for
from .spec import expand


def _fault_hook():
    """Test hooks, set by CALSIM_STUDY_FAULT (the durability tests; nothing else sets it).

    ``torn-kill-after:K``: after K rows, write half of the next one and SIGKILL this process;
    ``interrupt-after:K``: after K rows, send this process SIGINT, as Ctrl-C does;
    ``enospc-after:K``: after K rows, the results file is full (its appends go to /dev/full).
    Returns hook(results, row, rows_written) -> True if the row must not be written, or None.
    """
    kind, _, count = os.environ.get(FAULT_ENV, "").partition(":")
    if kind not in ("torn-kill-after", "interrupt-after", "enospc-after"):
        return None
    limit = int(count)

    def hook(results: ResultsFile, row: RunRow, written: int) -> bool:
        if written < limit:
            return False
        if kind == "interrupt-after":
            os.kill(os.getpid(), signal.SIGINT)
            return False
        if kind == "enospc-after":
            results.redirect_appends("/dev/full")  # the next append fails as on a full disk
            return False
        line = results.encode(row)
        results.write_raw(line[: len(line) // 2])
        os.kill(os.getpid(), signal.SIGKILL)
        return True

    return hook


def run_study(
    study: Study,
    folder: Path,
    executor=None,
    *,
    say: Callable[[str], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_row: Callable[[RunRow, StudyOutcome], None] | None = None,
    on_interrupt: Callable[[int, int, Path], None] | None = None,
) -> StudyOutcome:
    """Run every unfinished run of ``study`` into ``folder`` (created if new). Returns what it did.

    ``executor``: a PoolExecutor or DaskExecutor (default: a local pool, one worker per core).
    ``say(text)``: status lines; ``on_start(total, finished)`` once before the runs;
    ``on_row(row, outcome)`` after each finished run is written (the outcome so far); ``on_interrupt(done, total,
    results_path)`` on Ctrl-C, before the KeyboardInterrupt propagates.
    """
    say = say or (lambda text: None)
    executor = executor or PoolExecutor(default_workers())
    folder = Path(folder)
    runs = expand(study)
    resumed = check_folder(folder, study)
    outputs.make_folder(folder, "study folder")
    if not resumed:
        outputs.write_files({folder / STUDY_FILE: json.dumps(study.to_json(), indent=2) + "\n"})
    hook = _fault_hook()
    with ResultsFile(folder, columns_for(study)) as results:
        done, dropped = results.recover()
        pending = [r for r in runs if r.run_id not in done]
        finished = len(runs) - len(pending)
        if results.header_repaired:
            say(f"repaired the corrupt header of {results.path.name}")
        if dropped:
            say(f"dropped {dropped} torn or corrupt line(s) of {results.path.name}; those runs are redone")
        foreign = len(done) - finished
        if foreign:
            say(f"ignored {foreign} row(s) of {results.path.name} that are no run of this study (run ids not in the grid)")
        say(f"{len(runs)} runs: {finished} already done, {len(pending)} to run on {executor.describe()}")
        outcome = StudyOutcome(runs=len(runs), skipped=finished)
        if on_start is not None:
            on_start(len(runs), finished)

        def written(row: RunRow) -> None:
            nonlocal outcome
            if hook is not None and hook(results, row, outcome.ran):
                return
            results.append(row)
            outcome = replace(outcome, ran=outcome.ran + 1, failed=outcome.failed + row.failed)
            if on_row is not None:
                on_row(row, outcome)

        try:
            executor.run(pending, written)
        except KeyboardInterrupt:
            if on_interrupt is not None:
                on_interrupt(finished + outcome.ran, len(runs), results.path)
            raise
    return outcome
