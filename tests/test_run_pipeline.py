"""`calsim run` is the library's run(RunSpec) plus files: the same record, bit for bit; calibrate and run share their options."""

import json
from dataclasses import FrozenInstanceError

import pytest

from calsim.models import load_robot, make_world
from calsim.optim.studies.run import RunSpec, prepare_run, run
from calsim.sim.noise import IsotropicNoise

TIMING = {"wall_s"}


def test_the_library_run_gives_the_command_line_record(cli, tmp_path):
    folder = tmp_path / "r"
    assert cli("run", "--out", folder, "--method", "lm", "--poses", 12, "--validation-poses", 30, "--noise-mm", 0.01, "--no-record", "--quiet").code == 0
    from_cli = json.loads((folder / "result.json").read_text())
    spec = RunSpec(make_world("table2", load_robot("kr10-paper"), seed=0), IsotropicNoise(0.01), poses=12, validation_poses=30, method="lm")
    outcome = run(spec)
    from_api = outcome.record.to_json()
    assert set(from_cli) - set(from_api) == {"calibrated_arm"}  # what the command adds when it writes the robot file
    assert {k: v for k, v in from_api.items() if k not in TIMING} == {k: from_cli[k] for k in from_api if k not in TIMING}
    # the datasets are the ones the run folder holds
    assert (folder / "measurements.csv").read_text().count("\n") == outcome.case.identification.n + 1
    assert outcome.record.validation.n == 30 and outcome.record.extra["noise"] == spec.noise.describe()


def test_a_run_spec_is_frozen_and_checked_before_any_work():
    from calsim.files.exceptions import InputError

    spec = RunSpec(make_world("table2", load_robot("kr10-paper"), seed=0), IsotropicNoise(0.0), poses=2, method="lm")
    with pytest.raises(FrozenInstanceError):
        spec.poses = 20
    with pytest.raises(InputError, match="2 poses give 6 equations"):
        prepare_run(spec)


SHARED = ("tip_link", "base_link", "export_mjcf", "export_urdf", "robust", "tool_frame", "budget", "model", "payload_kg",
          "mass_scale", "compliance_joints", "fix", "free", "ridge", "cv", "quiet")


def test_calibrate_and_run_declare_their_common_options_once():
    from calsim.cli import calibrate_cmd

    for name in SHARED:
        a, b = calibrate_cmd.calibrate.__annotations__[name], calibrate_cmd.run.__annotations__[name]
        assert a == b and a.startswith("options."), (name, a, b)  # one declaration in cli/options.py
    # --method: declared in cli/options.py too, once per command, since their defaults differ (calibrate lm, run pso-aco)
    assert calibrate_cmd.calibrate.__annotations__["method"] == "options.CalibrateMethodOpt"
    assert calibrate_cmd.run.__annotations__["method"] == "options.RunMethodOpt"
