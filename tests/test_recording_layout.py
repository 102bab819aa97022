"""What the recording adds for the viewer (log10 convergence, named bars by unit, method colours) and the view command."""

import math

import numpy as np
import pytest

from calsim.cli.calibrate_cmd import execute_run
from calsim.models.error_sets import length_mask, make_error_table, param_names

from test_recording import read_back, scalars


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("layout") / "r"
    doc = execute_run(folder, quiet=True, echo=False)
    return folder, doc, read_back(folder / "run.rrd")


def static_values(entries, column):
    return [cols[column] for static, cols in entries if static and column in cols]


def tensor(entries, column) -> list:
    """The buffer of a static tensor component (bar chart values, abscissa)."""
    value = static_values(entries, column)[0][0]
    return list((value[0] if isinstance(value, list) else value)["buffer"])


def test_log10_convergence_is_the_log_of_the_best_curve(run):
    _, doc, entities = run
    best = scalars(entities["convergence/pso-aco/best"])
    np.testing.assert_allclose(scalars(entities["convergence/pso-aco/best_log10"]), np.log10(best), rtol=1e-12)
    bars = tensor(entities["convergence/pso-aco/best_log10_bars"], "BarChart:values")
    assert len(bars) == doc["nit"] and bars[-1] == pytest.approx(math.log10(doc["fitness_mm"]), rel=1e-12)


def test_named_bars_hold_each_parameter_error_in_its_unit(run):
    _, doc, entities = run
    truth = make_error_table("table2", 6).reshape(-1)
    found = np.array(doc["error_table"], float).reshape(-1)
    dependent = set(doc["identifiability"]["dependent"])
    by_unit = "params/final_error_by_unit"
    for k, (name, is_length) in enumerate(zip(param_names(6), length_mask(6))):
        unit = "mm" if is_length else "mrad"
        expected = (found[k] - truth[k]) * (1.0 if is_length else 1000.0)
        group, leaf = ("not_identifiable", f"{name}_{unit}") if name in dependent else ("lengths_mm" if is_length else "angles_mrad", name)
        entries = entities[f"{by_unit}/{group}/{leaf}"]
        assert tensor(entries, "BarChart:values") == pytest.approx([expected], rel=1e-12, abs=1e-15), name
        assert tensor(entries, "BarChart:abscissa") == [k]
    assert {p.rsplit("/", 1)[-1].rsplit("_", 1)[0] for p in entities if p.startswith(f"{by_unit}/not_identifiable/")} == dependent


def test_named_chart_rows_carry_each_parameter_name_and_value(run):
    """params/named_bars/<group>: one row per parameter, its name and value as labels, bar length to scale."""
    from calsim.cli.recording_charts import HALF_WIDTH, nice_limit

    _, doc, entities = run
    truth = make_error_table("table2", 6).reshape(-1)
    found = np.array(doc["error_table"], float).reshape(-1)
    dependent = set(doc["identifiability"]["dependent"])
    names, mask = param_names(6), length_mask(6)
    for group, pick in (("lengths_mm", lambda n, m: m and n not in dependent), ("angles_mrad", lambda n, m: not m and n not in dependent),
                        ("not_identifiable", lambda n, m: n in dependent)):
        chosen = [(k, n) for k, (n, m) in enumerate(zip(names, mask)) if pick(n, m)]
        expected = np.array([(found[k] - truth[k]) * (1.0 if mask[k] else 1000.0) for k, _ in chosen])
        base = f"params/named_bars/{group}"
        labels = static_values(entities[f"{base}/names"], "Points2D:labels")[0][0]
        assert list(labels) == [n for _, n in chosen]
        values = static_values(entities[f"{base}/values"], "Points2D:labels")[0][0]
        assert [float(v) for v in values] == pytest.approx(expected, rel=5e-3, abs=1e-12)  # printed with 3 significant digits: within half a unit of the third
        strips = static_values(entities[f"{base}/bars"], "LineStrips2D:strips")[0][0]
        lengths = np.array([np.asarray(s, float).reshape(-1, 2)[1, 0] for s in strips])
        np.testing.assert_allclose(lengths, expected * HALF_WIDTH / nice_limit(expected), rtol=1e-6)


def test_nice_limit_is_the_next_one_two_or_five():
    from calsim.cli.recording_charts import nice_limit

    assert [nice_limit([v]) for v in (0.186, 0.2, 0.21, 4.9, -7.0, 12.0, 0.0)] == pytest.approx([0.2, 0.2, 0.5, 5.0, 10.0, 20.0, 1.0])


def test_compare_recording_colours_runs_by_method(cli, tmp_path):
    rrd = tmp_path / "cmp.rrd"
    res = cli("compare", "--methods", "lm,pso", "--runs", 2, "--rrd", rrd, "--quiet")
    assert res.code == 0, res.err
    assert res.out.strip() == f"wrote {rrd}; open it with: calsim view {rrd}"  # --quiet keeps only the closing line
    entities = read_back(rrd)
    colour = {}
    for method in ("lm", "pso"):
        for r in (1, 2):
            (c,) = {tuple(v[0]) for v in static_values(entities[f"convergence/{method}/run{r}/best_log10"], "SeriesLines:colors")}
            colour.setdefault(method, set()).add(c)
    assert len(colour["lm"]) == 1 and len(colour["pso"]) == 1 and colour["lm"] != colour["pso"]


def test_tables_are_markdown_in_a_pipe(cli, tmp_path):
    res = cli("compare", "--methods", "lm", "--runs", 1)
    assert res.code == 0, res.err
    assert "| method | mean mm | std mm |" in res.out and "…" not in res.out


def test_view_refuses_a_file_that_is_not_a_recording(cli, tmp_path):
    csv = tmp_path / "m.csv"
    csv.write_text("q1_deg,x_mm\n0,1\n")
    res = cli("view", csv)
    assert res.code == 2 and len(res.err.strip().splitlines()) == 1 and "not a Rerun recording" in res.err


def test_view_without_a_display_suggests_the_web_viewer(cli, run, monkeypatch):
    folder, _, _ = run
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = cli("view", folder / "run.rrd")
    assert res.code == 2 and len(res.err.strip().splitlines()) == 1 and "--web" in res.err


def test_view_web_prints_a_local_webgl_url(cli, run):
    folder, _, _ = run
    res = cli("view", "--web", folder / "run.rrd", "--web-port", 9301, "--grpc-port", 9302, "--print-command")
    assert res.code == 0, res.err
    command, url = res.out.strip().splitlines()
    assert "--web-viewer" in command and "--bind 127.0.0.1" in command
    assert url == "http://127.0.0.1:9301/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9302%2Fproxy&renderer=webgl"


def test_uncertainty_lines_carry_their_unit(run):
    from calsim.optim.records import CalibrationRecord
    from calsim.optim.uncertainty import format_summary, quantity_unit

    _, doc, _ = run
    assert [quantity_unit(q) for q in ("da1", "dalpha1", "dtheta6", "dd2 + dd3", "da5 - 160*dtheta5", "dd5 + 160*dalpha5", "base_rz_rad", "tool_x_mm")] == [
        "mm", "rad", "rad", "mm", "mm", "mm", "rad", "mm"]
    lines = {line.split()[0]: line for line in format_summary(CalibrationRecord.from_json(doc)).splitlines()[1:] if line.startswith("  ")}
    assert " rad " in lines["dalpha1"] and " mm " in lines["da1"]
    # issue 17: compliances were printed in mm
    assert quantity_unit("c2_urad_per_nm") == quantity_unit("c3_urad_per_nm - 0.5*c2_urad_per_nm") == "µrad/(N m)"


def test_the_progress_bar_shows_no_nan_before_the_first_iteration():
    from rich.progress import Progress

    from calsim.cli.output import BestColumn

    progress = Progress()
    task = progress.add_task("pso-aco", total=10, best=float("nan"))
    assert BestColumn().render(progress.tasks[0]).plain == "best -"  # was "best nan mm"
    progress.update(task, best=3.1234567)
    assert BestColumn().render(progress.tasks[0]).plain == "best 3.123 mm"


def test_study_quartiles_are_paired_with_their_median(tmp_path):
    from calsim.cli.study_recording import write_recording
    from calsim.optim.studies.definition import Study
    from calsim.optim.studies.records import CellSummary, Quartiles

    def cell(m, floor):
        return CellSummary((), runs=1, failed=0, val_mean_mm=Quartiles(m, 0.8 * m, 1.3 * m), floor_mm=floor)

    curves = {
        "vs_poses": {((), 0.01): {"lm": [(10, cell(0.02, 0.015)), (20, cell(0.012, 0.011))], "pso": [(10, cell(0.5, 0.015)), (20, cell(0.3, 0.011))]}},
        "vs_noise": {},
    }
    path = tmp_path / "summary.rrd"
    write_recording(path, Study(axes=()), curves)
    entities = read_back(path)
    style = {}
    for method in ("lm", "pso"):
        for leaf in ("mean_mm", "q25_mm", "q75_mm"):
            entries = entities[f"study/noise_0.01/{method}/{leaf}"]
            style[method, leaf] = (tuple(static_values(entries, "SeriesLines:colors")[0][0]), static_values(entries, "SeriesLines:widths")[0][0])
    for method in ("lm", "pso"):
        colour, width = style[method, "mean_mm"]
        assert all(style[method, q][0] == colour and style[method, q][1] < width for q in ("q25_mm", "q75_mm"))
    assert style["lm", "mean_mm"][0] != style["pso", "mean_mm"][0]


def test_view_web_refuses_a_port_in_use(cli, run):
    import socket

    folder, _, _ = run
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        res = cli("view", "--web", folder / "run.rrd", "--web-port", port)
    assert res.code == 2 and f"port {port}" in res.err and "--web-port" in res.err and res.out == ""
