"""The README's Python example runs as written, and the command line gives the same result."""

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parent.parent / "README.md"
TIMING_KEYS = {"wall_s"}  # the only entries allowed to differ between two identical runs


def readme_example() -> str:
    text = README.read_text()
    section = text[text.index("## Python API") :]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_example_runs_and_reaches_the_noise_floor():
    scope: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(readme_example(), "README.md", "exec"), scope)
    cal = scope["cal"]
    printed = out.getvalue()
    assert cal.result.status.name in printed and "held-out mean" in printed
    # 20 poses at 0.01 mm: the held-out error is the noise floor, about 0.012 mm (docs/design.md)
    assert 0.006 < cal.validation.mean_mm < 0.025
    assert set(cal.identifiability.dependent) == {"dd3", "dtheta5", "dd5", "dalpha6", "dtheta6"}
    assert abs(cal.parameters["da2"] - scope["errors"][1, 0]) < 0.05


def test_the_cli_gives_the_api_document_bit_for_bit(cli, tmp_path):
    from calsim.models import load_robot, make_error_table, read_dataset
    from calsim.optim import calibrate

    m, v, out = tmp_path / "m.csv", tmp_path / "v.csv", tmp_path / "r.json"
    for path, n, seed in ((m, 20, 0), (v, 200, 1)):
        assert cli("simulate", "--errors", "table2", "--poses", n, "--noise-mm", 0.01, "--seed", seed, "--out", path).code == 0
    assert cli("calibrate", m, "--method", "lm", "--seed", 0, "--validate", v, "--out", out, "--quiet").code == 0
    from_cli = json.loads(out.read_text())
    robot = load_robot("kr10-paper")
    cal = calibrate(robot, read_dataset(m), method="lm", seed=0, validation=read_dataset(v))
    from_api = json.loads(json.dumps(cal.record.to_json()))
    extra = set(from_cli) - set(from_api)
    assert extra == {"dataset", "robot", "robot_name", "tool_offset_mm", "calibrated_arm"}  # what the command adds: where the data and robot came from, the exported arm
    assert {k: from_cli[k] for k in from_api if k not in TIMING_KEYS} == {k: v for k, v in from_api.items() if k not in TIMING_KEYS}
    assert np.array_equal(np.array(from_cli["error_table"]), cal.record.error_table)
    assert make_error_table("table2", 6).shape == (6, 4)
