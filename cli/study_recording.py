"""DIR/summary.rrd: the study's curves as Rerun time series.

Two timelines carry the x axes: ``poses`` (pose count N) and ``noise_nm`` (noise sigma in
nanometres, an integer sequence). Entity paths, with <scenario> the values of the varying axes
other than method, noise and poses (absent when none varies):

    study/<scenario>/noise_<sigma>/<method>/mean_mm   held-out error vs N      (timeline poses)
    study/<scenario>/poses_<N>/<method>/mean_mm       held-out error vs sigma  (timeline noise_nm)
    .../q25_mm, .../q75_mm                            the interquartile band: thin lines in the method's colour
    study/<scenario>/noise_<sigma>/noise_floor/mean_mm, .../poses_<N>/noise_floor/mean_mm

The fixed parameter comes before the method so that each plot of the default blueprint is one
subtree (every method and the floor). Values are medians over the repeats. One explicit
RecordingStream recorded to memory and written like every calsim output (files/outputs.py), so
the .rrd appears whole or not at all.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from calsim.files import outputs

APP_ID = "calsim-study"
FLOOR = "noise_floor"
FLOOR_COLOR = [150, 150, 150]
SERIES = (("mean_mm", "median"), ("q25_mm", "q25"), ("q75_mm", "q75"))
# a method's median and its interquartile pair share the method's colour; the quartiles are thin
WIDTH = {"median": 3.0, "q25": 1.0, "q75": 1.0}
LEGEND = {"median": "median", "q25": "IQR low (q25)", "q75": "IQR high (q75)"}


def _value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def entity(scenario: tuple, *parts) -> str:
    """Entity path under study/, every part escaped (method names may hold '+')."""
    names = [f"{k}_{_value(v)}" for k, v in scenario] + [str(p) for p in parts]
    return "/".join(["study", *(rr.escape_entity_path_part(n) for n in names)])


def noise_nm(sigma_mm: float) -> int:
    return int(round(sigma_mm * 1e6))


def _series(curves: dict) -> tuple[list[tuple], list[rrb.TimeSeriesView]]:
    """(entity, timeline, xs, ys, legend name) for every curve, and one view per plot."""
    out, views = [], []
    plots = [("vs_poses", "noise", "poses", lambda n: n), ("vs_noise", "poses", "noise_nm", noise_nm)]
    for kind, fixed_name, timeline, to_x in plots:
        for (scen, fixed), methods in curves[kind].items():
            group = f"{fixed_name}_{_value(fixed)}"
            floors = {}
            for method, points in methods.items():
                xs = [to_x(x) for x, _ in points]
                for leaf, stat in SERIES:
                    out.append((entity(scen, group, method, leaf), timeline, xs, [getattr(c.val_mean_mm, stat) for _, c in points], f"{method} {LEGEND[stat]}"))
                floors.update({to_x(x): c.floor_mm for x, c in points})
            xs = sorted(floors)
            out.append((entity(scen, group, FLOOR, "mean_mm"), timeline, xs, [floors[x] for x in xs], "noise floor"))
            title = f"held-out error vs {'pose count' if kind == 'vs_poses' else 'noise (nm)'}, {group.replace('_', ' ')}"
            scen_text = " ".join(f"{k} {_value(v)}" for k, v in scen)
            views.append(rrb.TimeSeriesView(origin=f"/{entity(scen, group)}", name=f"{title} {scen_text}".strip()))
    return out, views


def _style(name: str) -> rr.SeriesLines:
    """Line style from the legend name "<method> <statistic>": the method's colour, the statistic's width."""
    from .recording import method_color

    stat = next(k for k, v in LEGEND.items() if name.endswith(v))
    method = name[: -len(LEGEND[stat]) - 1]
    return rr.SeriesLines(names=name, colors=[method_color(method)], widths=WIDTH[stat])


def write_recording(path: Path, study, curves: dict) -> None:
    """Write the curves of a summarised study (a ``Study``, ``optim.studies.summary.curves``) to ``path``."""
    path = Path(path)
    series, views = _series(curves)
    # the same study summarised twice gives the same recording id
    recording_id = hashlib.sha256(json.dumps(study.to_json(), sort_keys=True).encode()).hexdigest()[:32]
    stream = rr.RecordingStream(APP_ID, recording_id=recording_id)
    memory = stream.memory_recording()
    if views:
        stream.send_blueprint(rrb.Blueprint(rrb.Tabs(*views), rrb.TimePanel(timeline="poses")), make_active=False, make_default=True)
    for entity_path, timeline, xs, ys, name in series:
        pairs = [(x, y) for x, y in zip(xs, ys) if y is not None]
        if not pairs:
            continue
        style = rr.SeriesLines(names=name, colors=FLOOR_COLOR, widths=2.0) if name == "noise floor" else _style(name)
        stream.log(entity_path, style, static=True)
        stream.send_columns(
            entity_path,
            indexes=[rr.TimeColumn(timeline, sequence=[x for x, _ in pairs])],
            columns=rr.Scalars.columns(scalars=[y for _, y in pairs]),
        )
    stream.flush()
    data = memory.drain_as_bytes()
    stream.disconnect()
    outputs.write_files({path: data}, derived=True)  # recomputed from results.csv (summary.py)
