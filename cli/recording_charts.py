"""The parameter errors as a chart a person reads: one named horizontal bar per parameter.

Rerun's bar chart has no category labels (its bars are indexed 0, 1, ...) and names a bar only
by its entity path in the legend. The final parameter errors are therefore also drawn as a small
2-D chart (``params/named_bars/<group>``): one row per parameter, its name left of the axis, a
bar from zero to its value and the value at the bar's end, a zero line and the scale at the top.
Chart units: the largest |value| spans ``HALF_WIDTH``; rows ``PITCH`` apart (the 2-D view keeps
square pixels, so the chart is laid out wider than tall, as the view is).
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

HALF_WIDTH = 100.0  # chart units from zero to the largest bar
PITCH = 10.0  # chart units between rows
BAR = 6.0  # bar thickness, chart units
LABEL_LIFT = 4.5  # chart units a label's point sits above its row
NAME_X = -HALF_WIDTH - 45.0  # where the names sit, left of the bars
GRID_COLOR = [110, 110, 110]
TEXT_COLOR = [70, 70, 70]  # label background: the viewer writes light text on it


def nice_limit(values) -> float:
    """The smallest 1, 2 or 5 x 10^k at or above max |values| (1 when all are zero or not finite)."""
    finite = np.abs(np.asarray(values, float))
    finite = finite[np.isfinite(finite)]
    biggest = float(np.max(finite, initial=0.0))
    if biggest <= 0.0:
        return 1.0
    power = 10.0 ** math.floor(math.log10(biggest))
    for step in (1.0, 2.0, 5.0, 10.0):
        if biggest <= step * power * (1 + 1e-12):
            return step * power
    return 10.0 * power


def bounds(n_rows: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y ranges (chart units; y points down) that hold ``n_rows`` rows, names, values and scale;
    wide, as the view in the default layout is (the view keeps the aspect ratio and fits the width)."""
    return (-2.2 * HALF_WIDTH, 2.2 * HALF_WIDTH), (-2.0 * PITCH, PITCH * max(n_rows, 1))


def log_named_chart(rec, entity: str, names, values, unit: str, colors) -> None:
    """``entity``/{bars,names,values,axis,scale}: the chart of ``values`` (B,) in ``unit``, static."""
    values = np.asarray(values, float)
    if values.size == 0:
        return
    limit = nice_limit(values)
    width = np.nan_to_num(values) * (HALF_WIDTH / limit)
    y = PITCH * np.arange(values.size)
    text = [f"{v:+.3g}" for v in values]
    # a thick line is a filled bar (a 2-D box is drawn as its outline); labels take their entity's colour as background
    bars = [[[0.0, row], [w, row]] for w, row in zip(width, y)]
    rec.log(f"{entity}/bars", rr.LineStrips2D(bars, colors=colors, radii=[BAR / 2], labels=[f"{n} {t} {unit}" for n, t in zip(names, text)], show_labels=False), static=True)
    text_y = y - LABEL_LIFT  # the viewer draws a label below its point: lift it to the bar's row
    rec.log(f"{entity}/names", rr.Points2D(np.stack([np.full(values.size, NAME_X), text_y], axis=1), radii=[0.0], colors=colors,
                                           labels=list(names), show_labels=True), static=True)
    ends = np.stack([np.where(width >= 0, np.maximum(width, 0) + 22.0, np.minimum(width, 0) - 22.0), text_y], axis=1)
    rec.log(f"{entity}/values", rr.Points2D(ends, radii=[0.0], colors=colors, labels=text, show_labels=True), static=True)
    top, bottom = -PITCH, PITCH * (values.size - 0.5)
    rec.log(f"{entity}/axis", rr.LineStrips2D([[[0.0, top], [0.0, bottom]]], colors=[TEXT_COLOR], radii=[0.5]), static=True)
    rec.log(f"{entity}/grid", rr.LineStrips2D([[[x, top], [x, bottom]] for x in (-HALF_WIDTH, HALF_WIDTH)], colors=[GRID_COLOR], radii=[0.25]), static=True)
    rec.log(f"{entity}/scale", rr.Points2D([[-HALF_WIDTH, top - 5.0], [0.0, top - 5.0], [HALF_WIDTH, top - 5.0]], radii=[0.0], colors=[TEXT_COLOR],
                                           labels=[f"{-limit:+.3g} {unit}", f"0 {unit}", f"{limit:+.3g} {unit}"], show_labels=True), static=True)


# the three charts: entity group, view title, unit
GROUPS = (
    ("lengths_mm", "final error of the length parameters (identified - true), mm", "mm"),
    ("angles_mrad", "final error of the angle parameters (identified - true), mrad", "mrad"),
    ("not_identifiable", "not identifiable from these data (mm / mrad): any value fits", "mm / mrad"),
)


def group_masks(names, length_mask, dependent) -> dict[str, np.ndarray]:
    """group -> (P,) bool: which parameters each chart holds (the ones the data cannot identify on their own chart)."""
    chosen = np.array([n in dependent for n in names], bool)
    mask = np.ones(len(names), bool) if length_mask is None else np.asarray(length_mask, bool)
    return {"lengths_mm": mask & ~chosen, "angles_mrad": ~mask & ~chosen, "not_identifiable": chosen}


def named_bars_view(group: str, n_rows: int) -> rrb.Spatial2DView:
    """The 2-D view of one group's chart, bounded to its ``n_rows`` rows."""
    x_range, y_range = bounds(n_rows)
    title = dict((g, t) for g, t, _ in GROUPS)[group]
    return rrb.Spatial2DView(origin=f"params/named_bars/{group}", name=title, visual_bounds=rrb.VisualBounds2D(x_range=x_range, y_range=y_range))


def log_named_charts(rec, names, values, length_mask, dependent, colors) -> None:
    """params/named_bars/<group>: the three charts of ``values`` (P,) (mm for lengths, mrad for angles), ``colors`` (P, 3)."""
    values, colors = np.asarray(values, float), np.asarray(colors)
    picks = group_masks(names, length_mask, dependent)
    for group, _, unit in GROUPS:
        pick = picks[group]
        log_named_chart(rec, f"params/named_bars/{group}", [n for n, m in zip(names, pick) if m], values[pick], unit, colors[pick])
