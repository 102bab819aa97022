"""`calsim models --select` builds the models as `calibrate` does: the +compliance options and --ridge reach the table."""

from __future__ import annotations

import pytest

from calsim.models.dataset import read_dataset
from calsim.models.robot import load_robot
from calsim.optim.misfit import noise_statement
from calsim.optim.model_selection import select
from calsim.optim.studies.run import compliance_options


def _table(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("  ")]  # the rows, not the timing line


def test_select_passes_the_options_as_calibrate_builds_them(cli, tmp_path, monkeypatch):
    import calsim.optim.model_selection as model_selection

    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 12, "--noise-mm", 0.01).code == 0
    seen = {}

    def capture(robot, dataset, **kwargs):
        seen.update(kwargs)
        raise SystemExit(0)  # the arguments are what this test checks; nothing is fitted

    monkeypatch.setattr(model_selection, "select", capture)
    assert cli("models", "--select", data, "--payload-kg", 2, "--mass-scale", 1.2, "--compliance-joints", "2,3", "--ridge", "0.001").code == 0
    assert seen["model_options"] == compliance_options(2.0, 1.2, (2, 3)) and seen["ridge"] == 0.001
    assert cli("models", "--select", data).code == 0
    assert seen["model_options"] == compliance_options(None, 1.0, None) and seen["ridge"] == "auto"
    assert cli("models", "--select", data, "--ridge", "none").code == 0
    assert seen["ridge"] is None  # plain least squares, as calibrate --ridge none


@pytest.mark.slow  # three cross-validations of every model (~25 s on a shared machine)
def test_select_takes_the_compliance_options_and_the_ridge_of_calibrate(cli, tmp_path):
    data = tmp_path / "m.csv"
    assert cli("simulate", "--out", data, "--poses", 20, "--noise-mm", 0.01, "--compliance", "kr10").code == 0
    res = cli("models", "--select", data, "--payload-kg", 2, "--mass-scale", 1.2, "--compliance-joints", "2,3", "--ridge", "0.001")
    assert res.code == 0, res.err
    dataset = read_dataset(data)
    expected = select(load_robot("kr10-paper"), dataset, ridge=0.001, noise=noise_statement(dataset, None)[0],
                      model_options=compliance_options(2.0, 1.2, (2, 3)))
    assert _table(res.out) == expected.lines()[1:]  # the same models, built with the same options, the same lambda
    assert all(r.ridge == 0.001 for r in expected.rows if r.ridge is not None) and "ridge fixed" in res.out
    default = cli("models", "--select", data, "--ridge", "0.001")
    rows = lambda text: {line.split()[0]: line for line in _table(text)}  # noqa: E731
    changed = [m for m, line in rows(res.out).items() if line != rows(default.out)[m]]
    assert changed and all("+compliance" in m for m in changed)  # the options act on the compliance models only


def test_compliance_options_without_select_are_refused_in_one_line(cli):
    res = cli("models", "--payload-kg", 3)
    assert res.code == 2 and res.err.startswith("calsim: error:") and "--select" in res.err and len(res.err.strip().splitlines()) == 1
    res = cli("models", "--select", "nothing.csv", "--payload-kg", -1)
    assert res.code == 2 and "--payload-kg" in res.err
