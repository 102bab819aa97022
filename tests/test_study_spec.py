"""Study definitions: the TOML file and the options, seeds from parameters, bad input caught up front."""

import socket

import pytest

from calsim.cli import study_cmd  # noqa: F401  (registers the command)
from calsim.optim.studies.spec import build_study, expand, load_study_file, seeds
from calsim.files.exceptions import InputError

FULL = """
seed = 7
repeats = 2
validation_poses = 50

[grid]
robots = ["kr10-paper"]
tool_offsets_mm = ["robot", [30, 20, 100]]
errors = ["table2", { set = "random", seeds = [1, 2], length_mm = 0.1, angle_rad = 0.001 }]
noise = [0, 0.01, "tracker"]
poses = [10, 20]
methods = ["lm", "pso"]
compliance = ["off", "kr10", { name = "soft", stiffness_nm_per_rad = [1e5, 1e5, 1e5, 1e4, 1e4, 1e4], link_mass_kg = [40, 30, 25, 12, 4, 1] }]
payload_kg = [0, 10]
encoder_step_deg = [0, 0.001]
backlash_deg = [0]
"""


def test_study_file_gives_the_canonical_grid(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(FULL)
    study = load_study_file(path)
    assert study.values("tool_offsets_mm") == ("robot", "30.0,20.0,100.0")
    assert study.values("errors") == ("table2", "random:1:0.1:0.001", "random:2:0.1:0.001")
    assert study.values("noise") == (0.0, 0.01, "tracker")
    assert study.values("compliance") == ("off", "kr10", "soft")
    assert study.compliance_model("soft").stiffness_nm_per_rad[0] == 1e5 and study.compliance_model("soft").payload_kg == 0.0
    assert (study.seed, study.repeats, study.validation_poses) == (7, 2, 50)
    assert study.to_json()["compliance_models"]["soft"]["stiffness_nm_per_rad"][0] == 1e5  # study.json's form
    runs = expand(study)
    # repeats x tools x errors x noise x poses x methods x (compliance, payload) x encoder; with
    # compliance off the payload does nothing and is one cell: 1 + 2 + 2 combinations
    assert len(runs) == 2 * 2 * 3 * 3 * 2 * 2 * 5 * 2
    assert {dict(r.params)["payload_kg"] for r in runs if dict(r.params)["compliance"] == "off"} == {0.0}
    assert len({r.run_id for r in runs}) == len(runs)


def test_options_and_file_define_the_same_study(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('repeats = 3\n[grid]\nnoise = [0, 0.02]\nposes = [10, 20]\nmethods = ["lm", "pso"]\n')
    from_options = study_cmd.study_from_options({"noise": "0,0.02", "poses": "10,20", "methods": "lm,pso", "runs": 3})
    assert load_study_file(path) == from_options


def test_seeds_come_from_the_parameters_not_the_order():
    study = build_study({"noise": [0.0, 0.02], "poses": [10, 20], "methods": ["lm", "pso"]}, {"repeats": 2})
    flipped = build_study({"noise": [0.02, 0.0], "poses": [20, 10], "methods": ["pso", "lm"]}, {"repeats": 2})
    by_id = {r.run_id: r for r in expand(study)}
    for run in expand(flipped):
        assert (by_id[run.run_id].data_seed, by_id[run.run_id].method_seed) == (run.data_seed, run.method_seed)
    params = dict(expand(study)[0].params)
    base = seeds(params, 0, 0)
    assert seeds({**params, "noise": 0.02, "method": "pso"}, 0, 0)[0] == base[0]  # paired data
    assert seeds({**params, "method": "pso"}, 0, 0)[1] != base[1]
    assert seeds(params, 1, 0)[0] != base[0] and seeds(params, 0, 1)[0] != base[0]
    assert seeds({**params, "errors": "zero"}, 0, 0)[0] != base[0]


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


BAD_FILES = {
    "unknown method": ('[grid]\nmethods = ["lm", "newton"]\n', "unknown method 'newton'"),
    "empty axis": ("[grid]\nposes = []\n", "axis 'poses' is empty"),
    "negative noise": ("[grid]\nnoise = [0.01, -0.02]\n", "noise sigma (mm) must be >= 0"),
    "unknown axis": ("[grid]\nnoises = [0.01]\n", "unknown study axis noises"),
    "too few poses": ("[grid]\nposes = [5, 20]\n", "use at least 7 poses"),
    "repeated value": ("[grid]\nposes = [20, 20]\n", "lists 20 more than once"),
    "unknown compliance": ('[grid]\ncompliance = ["kr16"]\n', "unknown compliance 'kr16'"),
    "negative payload": ("[grid]\npayload_kg = [-1]\n", "payload_kg must be >= 0"),
    "bad error set": ('[grid]\nerrors = ["random:x"]\n', "seed must be an integer"),
    "zero repeats": ("repeats = 0\n", "must be at least 1"),
    "margin too wide": ("margin_deg = 100.0\n", "leaves no room"),
    "not toml": ("[grid\n", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_study_file_fails_before_any_run(case, tmp_path, cli):
    text, message = BAD_FILES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    res = cli("study", "--file", path, "--out", out)
    assert res.code == 2
    assert res.err.startswith("calsim: error: ") and res.err.count("\n") == 1
    assert message in res.err
    assert not out.exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--noise", "0.01,-0.01"], "must be >= 0"),
        (["--methods", ""], "axis 'methods' is empty"),
        (["--methods", "lm,bogus"], "unknown method 'bogus'"),
        (["--tool-offsets", "1,2"], "three numbers"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--dask", f"tcp://127.0.0.1:{_closed_port()}", "--dask-timeout-s", "1"], "no Dask scheduler answers"),
    ],
)
def test_bad_options_fail_before_any_run(args, message, tmp_path, cli):
    if "--dask" in args:
        import distributed  # noqa: F401  (a test dependency: fail, never skip, when it is missing)
    out = tmp_path / "out"
    res = cli("study", *args, "--out", out)
    assert res.code == 2 and message in res.err and res.err.count("\n") == 1, res.err
    assert not out.exists()


def test_folder_that_is_not_a_study_is_refused(tmp_path, cli):
    (tmp_path / "notes.txt").write_text("mine")
    res = cli("study", "--out", tmp_path, "--poses", "10")
    assert res.code == 2 and "not a study folder" in res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_grid_options_and_a_file_do_not_mix(tmp_path, cli):
    path = tmp_path / "s.toml"
    path.write_text("[grid]\nposes = [10]\n")
    res = cli("study", "--file", path, "--poses", "20", "--out", tmp_path / "out")
    assert res.code == 2 and "not both" in res.err


def test_summary_of_a_folder_that_is_not_a_study(tmp_path, cli):
    res = cli("study", "--summary", tmp_path)
    assert res.code == 2 and "no study.json" in res.err


@pytest.mark.parametrize("bad", [{"stiffness_nm_per_rad": [1e5] * 5, "link_mass_kg": [1.0] * 6}, {"stiffness_nm_per_rad": "stiff"}])
def test_bad_custom_compliance_is_refused(bad):
    with pytest.raises(InputError):
        build_study({"compliance": [{"name": "mine", **bad}]}, {})
