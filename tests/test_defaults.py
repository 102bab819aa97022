"""One meaning for an omitted --noise-mm on every command, and one default method for run and studies (calibrate: lm, tests/test_verdict.py)."""

import json

from calsim.models.dataset import read_dataset
from calsim.optim.registry import DEFAULT_METHOD
from calsim.optim.studies.spec import build_study


def test_measuring_commands_default_to_the_tracker_model_and_noise_mm_zero_is_noise_free(cli, tmp_path):
    default, free = tmp_path / "d.csv", tmp_path / "f.csv"
    assert cli("simulate", "--poses", 5, "--out", default).code == 0
    assert cli("simulate", "--poses", 5, "--noise-mm", 0, "--out", free).code == 0
    assert read_dataset(default).meta["noise"]["model"] == "tracker"
    assert read_dataset(free).meta["noise"] == {"model": "isotropic", "sigma_mm": 0.0}
    assert (read_dataset(default).points_mm != read_dataset(free).points_mm).all()  # same poses, noisy points
    res = cli("simulate", "--poses", 5, "--noise-model", "isotropic", "--out", tmp_path / "x.csv")
    assert res.code == 2 and "--noise-mm" in res.err and not (tmp_path / "x.csv").exists()


def test_run_and_studies_share_the_default_method_and_noise(cli, tmp_path):
    assert cli("run", "--poses", 12, "--validation-poses", 5, "--no-record", "--quiet", "--out", tmp_path / "r").code == 0
    doc = json.loads((tmp_path / "r" / "result.json").read_text())
    assert doc["method"] == DEFAULT_METHOD and doc["noise"]["model"] == "tracker"
    study = build_study({}, {})
    assert study.values("methods") == (DEFAULT_METHOD,) and study.values("noise") == ("tracker",)
