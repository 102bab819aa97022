"""`calsim calibrate` is the library's prepare_calibrate(CalibrateSpec) plus files: the same record, bit for bit."""

import json
from dataclasses import FrozenInstanceError
from pathlib import Path

import pytest

from calsim.files.exceptions import InputError
from calsim.models import load_robot
from calsim.models.dataset import read_dataset
from calsim.optim.studies.calibrate_spec import CalibrateSpec, prepare_calibrate

DATA = Path(__file__).resolve().parent.parent / "data"
IDENT, HELD_OUT = DATA / "table2-n20-noise10um.csv", DATA / "table2-n20-noise10um-val.csv"
TIMING = {"wall_s"}


def _spec(**options) -> CalibrateSpec:
    """The shipped identification file against kr10-paper, the held-out file beside it."""
    arm = load_robot("kr10-paper")
    return CalibrateSpec(arm, read_dataset(IDENT, robot=arm), IDENT, validation=HELD_OUT, **options)


def test_the_library_case_gives_the_command_line_record(cli, tmp_path):
    out = tmp_path / "result.json"
    assert cli("calibrate", IDENT, "--method", "lm", "--validate", HELD_OUT, "--out", out, "--quiet").code == 0
    from_cli = json.loads(out.read_text())
    case = prepare_calibrate(_spec(method="lm"))
    from_api = case.calibrate().record.to_json()
    assert set(from_cli) - set(from_api) == {"calibrated_arm"}  # what the command adds when it writes the robot file
    assert {k: v for k, v in from_api.items() if k not in TIMING} == {k: from_cli[k] for k in from_api if k not in TIMING}


def test_the_case_holds_both_files_and_the_built_model():
    case = prepare_calibrate(_spec(method="lm", model="dh+compliance", payload_kg=5.0, bound_mm=0.5))
    assert (case.identification.n, case.validation.n) == (20, 200)  # the held-out file is read, not the identification one twice
    assert case.model.name == "dh+compliance" and case.title == "calsim calibrate table2-n20-noise10um.csv --method lm --model dh+compliance"
    assert case.entries["dataset"] == str(IDENT) and case.entries["robot"] == "kr10-paper"
    upper = dict(zip(case.model.names, case.bounds[1]))
    assert upper["da1"] == 0.5 and upper["dd6"] == 0.5 and upper["dalpha1"] == 0.05  # --bound-mm 0.5 moved the lengths only (default 0.25 mm)
    assert upper["c2_urad_per_nm"] > 1  # the compliance terms keep their own box, urad/Nm
    assert case.calibrate_options()["validation"] is case.validation and case.notes == []


def test_a_calibrate_spec_is_frozen_and_its_box_checked():
    spec = _spec(method="lm", bound_mm=float("nan"))
    with pytest.raises(FrozenInstanceError):
        spec.seed = 1
    with pytest.raises(InputError, match="--bound-mm must be finite and positive, got nan"):
        prepare_calibrate(spec)
