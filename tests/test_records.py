"""Typed records: result.json is their serialisation, older files read, the figures are what they say."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calsim.models import load_robot, read_dataset
from calsim.optim import calibrate
from calsim.optim.records import SCHEMA_VERSION, CalibrationRecord, ErrorFigures, Prediction, PredictedFigures, Validation

DATA = Path(__file__).resolve().parent.parent / "data"
BEFORE = Path(__file__).resolve().parent / "data" / "result-before-schema" / "result.json"
TOL = 1e-9  # mm / rad: the fixture was made in another environment (tests/data/README.md)


@pytest.fixture(scope="module")
def lm():
    robot = load_robot("kr10-paper")
    data, val = read_dataset(DATA / "table2-n20-noise10um.csv"), read_dataset(DATA / "table2-n20-noise10um-val.csv")
    return robot, data, val, calibrate(robot, data, method="lm", validation=val)


def dh_positions(robot, errors, q_deg):
    """(N, 3) target positions, mm, by the standard DH product of docs/design.md, written out here."""
    out = []
    for q in np.radians(q_deg):
        t = np.eye(4)
        for j, (joint, (da, dalpha, dtheta, dd)) in enumerate(zip(robot.joints, errors)):
            th = joint.theta_offset_rad + joint.sign * q[j] + dtheta
            al, a, d = joint.alpha_rad + dalpha, joint.a_mm + da, joint.d_mm + dd
            ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
            t = t @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
        out.append((t @ np.append(robot.tool_offset_mm, 1.0))[:3])
    return np.array(out)


def test_validation_figures_match_an_independent_forward_kinematics(lm):
    robot, _, val, cal = lm
    errors = np.array(cal.record.error_table)
    measured = np.linalg.norm(dh_positions(robot, errors, val.q_deg) - val.points_mm, axis=1)
    truth = np.linalg.norm(dh_positions(robot, errors, val.q_deg) - dh_positions(robot, val.true_error_table, val.q_deg), axis=1)
    v = cal.validation
    assert isinstance(v, Validation) and v.n == 200
    assert v.mean_mm == pytest.approx(measured.mean(), rel=1e-9) and v.max_mm == pytest.approx(measured.max(), rel=1e-9)
    assert v.rms_mm == pytest.approx(np.sqrt(np.mean(measured**2)), rel=1e-9)
    assert v.truth.mean_mm == pytest.approx(truth.mean(), rel=1e-9) and v.truth.max_mm == pytest.approx(truth.max(), rel=1e-9)
    # the prediction: the sidecar's noise (0.01 mm per axis) on top of the model error it predicts against the truth
    p = v.predicted
    assert p.noise_mm == 0.01 and p.noise_source == "validation sidecar"
    assert p.truth.mean_mm < p.mean_mm and p.mean_mm_5_95[0] < p.mean_mm < p.mean_mm_5_95[1]
    assert p.rms_mm**2 == pytest.approx(p.truth.rms_mm**2 + 3 * 0.01**2, rel=1e-9)  # independent noise adds in quadrature
    assert cal.record.parameters == dict(zip(cal.problem.names, cal.result.x.tolist()))


def test_every_record_reads_back_from_its_json(lm):
    *_, cal = lm
    record = cal.record
    assert CalibrationRecord.from_json(json.loads(json.dumps(record.to_json()))) == record
    assert Validation.from_json(record.validation.to_json()) == record.validation
    assert Prediction.from_json(record.validation.predicted.to_json()) == record.validation.predicted
    figures = ErrorFigures(1.0, None, 3.0)
    assert ErrorFigures.from_json(figures.to_json()) == figures
    assert PredictedFigures.from_json(PredictedFigures(1.0, 2.0, 3.0, (0.5, 1.5)).to_json()) == PredictedFigures(1.0, 2.0, 3.0, (0.5, 1.5))
    assert record.to_json()["schema_version"] == SCHEMA_VERSION


def test_a_swarm_record_with_a_polish_and_a_stated_sigma_reads_back(lm):
    robot, data, val, _ = lm
    cal = calibrate(robot, data, method="pso", budget=2000, validation=val, noise_mm=0.01)
    v = cal.validation
    assert v.predicted.at is not None and "evaluated_at" in cal.record.uncertainty  # the covariance belongs to the polish
    assert v.predicted_at_stated_sigma.parameter_sigma.startswith("stated")
    assert CalibrationRecord.from_json(json.loads(json.dumps(cal.record.to_json()))) == cal.record


def test_a_result_written_before_the_schema_field_reads_into_the_record(lm):
    *_, cal = lm
    old = json.loads(BEFORE.read_text())
    assert "schema_version" not in old
    record = CalibrationRecord.from_json(old)
    assert {k: v for k, v in record.to_json().items() if k != "schema_version"} == old  # nothing lost, nothing added
    assert record.extra["dataset"] == "data/table2-n20-noise10um.csv" and record.calibrated_arm is not None
    now = cal.record
    assert record.method == now.method == "lm" and record.not_identified == now.not_identified
    assert np.allclose(record.x, np.array(list(now.parameters.values())), rtol=0, atol=TOL)
    for a, b in ((record.validation, now.validation), (record.validation.truth, now.validation.truth)):
        assert np.allclose([a.mean_mm, a.rms_mm, a.max_mm], [b.mean_mm, b.rms_mm, b.max_mm], rtol=0, atol=TOL)
    assert record.validation.predicted.mean_mm == pytest.approx(now.validation.predicted.mean_mm, abs=TOL)


def test_a_newer_schema_is_refused():
    old = json.loads(BEFORE.read_text())
    with pytest.raises(ValueError, match="schema_version"):
        CalibrationRecord.from_json({**old, "schema_version": SCHEMA_VERSION + 1})


def test_a_record_is_frozen(lm):
    *_, cal = lm
    with pytest.raises(AttributeError):
        cal.record.method = "pso"
    assert replace(cal.record, warnings=("w",)).to_json()["warnings"] == ["w"]


# --- comparisons -----------------------------------------------------------------------------------

from calsim.optim.records import ComparisonRecord, MethodSummary, RankSum  # noqa: E402

BEFORE_COMPARE = BEFORE.with_name("compare.json")


@pytest.fixture(scope="module")
def comparison():
    from calsim.optim.studies.compare import compare, seed_case

    robot = load_robot("kr10-paper")
    data, val = seed_case(robot)
    return compare(robot, data, methods=("lm", "pso"), runs=3, validation=val, budget=1000)


def test_a_comparison_summarises_its_runs(comparison):
    import statistics

    for row in comparison.rows:
        funs = [r.result.fun for r in comparison.runs[row.method]]
        assert isinstance(row, MethodSummary) and row.runs == 3 and row.fitness_runs == tuple(funs)
        assert row.fitness_mean == pytest.approx(statistics.fmean(funs), rel=1e-12) and row.fitness_std == pytest.approx(statistics.stdev(funs), rel=1e-9)
        assert row.validation_mean_mm == pytest.approx(statistics.fmean(r.val_mean for r in comparison.runs[row.method]), rel=1e-12)
        assert [m.level_mm for m in row.milestones] == [1.0, 0.1]
    (test,) = comparison.ranksums
    assert isinstance(test, RankSum) and (test.a, test.b, test.lower) == ("lm", "pso", "lm")
    # the rank-sum statistic by hand: lm's three runs rank 1..3 of 6, z = (6 - 3 * 7 / 2) / sqrt(3 * 3 * 7 / 12)
    assert test.statistic == pytest.approx((6 - 10.5) / (63 / 12) ** 0.5, rel=1e-12)


def test_a_comparison_record_reads_back_from_its_json(comparison):
    record = comparison.record("t")
    assert ComparisonRecord.from_json(json.loads(json.dumps(record.to_json()))) == record
    assert MethodSummary.from_json(record.methods[0].to_json()) == record.methods[0]
    assert comparison.csv().splitlines()[0].startswith("method,runs,fitness_mean") and "fitness_runs" not in comparison.csv()


def test_a_compare_json_written_before_the_schema_field_reads_into_the_record():
    old = json.loads(BEFORE_COMPARE.read_text())
    assert "schema_version" not in old
    record = ComparisonRecord.from_json(old)
    assert {k: v for k, v in record.to_json().items() if k != "schema_version"} == old
    lm = next(m for m in record.methods if m.method == "lm")
    assert lm.runs == 2 and lm.milestone(1.0).runs_reached == 2 and record.budget == 4000
