"""The study's typed records (definition.Study, records.*): one to_json/from_json each, older files still read."""

import json
import shutil
from pathlib import Path

import pytest

from calsim.files.exceptions import InputError
from calsim.optim.result import StopReason
from calsim.optim.studies.definition import Study
from calsim.optim.studies.execution import PoolExecutor
from calsim.optim.studies.records import Quartiles, RunRow, StudyOutcome, StudySummary
from calsim.optim.studies.results import read_results, read_study_json
from calsim.optim.studies.spec import build_study, expand
from calsim.optim.studies.study import run_study
from calsim.sim.compliance import Compliance
from cross_env import assert_rows_close

DATA = Path(__file__).resolve().parent / "data"
# a folder written before the typed records, summary.json without "format" (tests/data/README.md: 32 runs,
# models dh and offsets, a custom compliance table, budget "paper")
RECORDS = DATA / "study-before-records"
BEFORE_BUDGETS = DATA / "study-before-0.2"  # no "budget" key, no models axis (tests/test_study.py)
SOFT = Compliance("soft", (3e5, 2e5, 2e5, 3e4, 3e4, 1.5e4), (40.0, 30.0, 25.0, 12.0, 4.0, 1.0), 0.0, (0.0, 0.0, 100.0))


def test_an_older_study_json_reads_into_a_study_and_writes_back_byte_for_byte():
    study = read_study_json(RECORDS)
    assert (study.seed, study.repeats, study.validation_poses, study.margin_deg, study.budget) == (3, 1, 40, 6.0, None)
    assert study.budget_written and study.values("models") == ("dh", "offsets") and study.values("compliance") == ("off", "soft")
    assert study.values("tool_offsets_mm") == ("robot", "30.0,20.0,100.0") and study.values("errors") == ("table2", "realistic:1")
    assert study.compliance_models == (SOFT,) and study.compliance_model("soft") == SOFT and study.compliance_model("off") is None
    assert json.dumps(study.to_json(), indent=2) + "\n" == (RECORDS / "study.json").read_text()
    assert len(expand(study)) == 32


def test_a_study_json_from_before_budgets_and_models_reads_with_their_defaults():
    study = read_study_json(BEFORE_BUDGETS)
    assert study.budget is None and not study.budget_written and study.values("models") == ("dh",)
    assert all(run.budget is None for run in expand(study))
    assert "budget" not in study.to_json() and "models" not in study.to_json()["grid"]
    assert json.dumps(study.to_json(), indent=2) + "\n" == (BEFORE_BUDGETS / "study.json").read_text()


def test_another_schema_version_is_refused():
    doc = json.loads((RECORDS / "study.json").read_text())
    with pytest.raises(InputError, match="not a study definition of this calsim version"):
        Study.from_json({**doc, "format": 2})
    summary = json.loads((RECORDS / "summary.json").read_text())
    with pytest.raises(InputError, match="summary format 2"):
        StudySummary.from_json({**summary, "format": 2})


def _first_row(folder: Path) -> RunRow:
    return read_results(folder)[0]


def _records():
    """One instance of every record, made by the code that makes them (not by hand)."""
    summary = StudySummary.from_json(json.loads((RECORDS / "summary.json").read_text()))
    built = build_study({"noise": [0.0, "tracker"], "models": ["dh", "offsets"], "compliance": ["off", {"name": "soft", **{
        k: list(v) for k, v in (("stiffness_nm_per_rad", SOFT.stiffness_nm_per_rad), ("link_mass_kg", SOFT.link_mass_kg))}}]}, {"budget": "paper"})
    return {
        "Study": built,
        "Study before budgets": read_study_json(BEFORE_BUDGETS),
        "StudyOutcome": StudyOutcome(runs=32, skipped=30, ran=2, failed=1),
        "RunRow": _first_row(RECORDS),
        "failed RunRow": RunRow("00ff", status=StopReason.FAILED, error="ValueError: no"),
        "Quartiles": summary.cells[0].val_mean_mm,
        "empty Quartiles": Quartiles(),
        "CellSummary": summary.cells[-1],
        "EffectComparison": summary.effects[0],
        "StudySummary": summary,
    }


@pytest.mark.parametrize("name", list(_records()))
def test_from_json_of_to_json_is_the_record(name):
    record = _records()[name]
    doc = json.loads(json.dumps(record.to_json()))  # through the text, as in the files
    assert type(record).from_json(doc) == record


def test_an_older_summary_json_without_a_format_reads_and_holds_the_rows_medians():
    doc = json.loads((RECORDS / "summary.json").read_text())
    assert "format" not in doc
    summary = StudySummary.from_json(doc)
    assert summary.to_json() == {"format": 1, **doc}
    assert summary.study == read_study_json(RECORDS) and summary.total_runs == 32 and summary.ignored_rows == 0
    rows = {tuple(getattr(r, c) for c, _ in summary.cells[0].params): r for r in read_results(RECORDS)}
    assert len(summary.cells) == 32
    for cell in summary.cells:  # one repeat per cell: every quartile is the row's own value
        row = rows[tuple(v for _, v in cell.params)]
        assert cell.runs == 1 and cell.failed == 0
        assert cell.val_mean_mm == Quartiles(row.val_mean_mm, row.val_mean_mm, row.val_mean_mm)
        assert cell.mismatch_mm.median == row.mismatch_mm and cell.nfev.median == float(row.nfev)
    on = [e for e in summary.effects if dict(e.params)["encoder_step_deg"] == 0.001 and dict(e.params)["compliance"] == "off"]
    assert on and all(e.excess_over_off_mm == pytest.approx(e.on_mm - e.off_mm, rel=1e-12) for e in on)


def test_an_older_folder_resumes_and_its_redone_run_gives_the_old_row(tmp_path):
    folder = tmp_path / "old"
    shutil.copytree(RECORDS, folder)
    lines = (folder / "results.csv").read_text().splitlines(keepends=True)
    (folder / "results.csv").write_text("".join(lines[:-1]))  # as if interrupted before the last run
    outcome = run_study(read_study_json(folder), folder, PoolExecutor(1))
    assert outcome == StudyOutcome(runs=32, skipped=31, ran=1, failed=0)
    kept = (folder / "results.csv").read_text().splitlines(keepends=True)
    assert kept[:-1] == lines[:-1]  # the old rows untouched, byte for byte
    assert (folder / "study.json").read_bytes() == (RECORDS / "study.json").read_bytes()  # a resume never rewrites it
    timeless = lambda f: {r.run_id: r.timeless() for r in read_results(f)}  # noqa: E731
    assert_rows_close(timeless(folder), timeless(RECORDS))  # another environment's rounding: cross_env.py's tolerances
