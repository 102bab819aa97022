"""Rerun recordings of runs: the whole story of a calibration in one ``.rrd`` file.

Only this module imports rerun. Everything goes through an explicit ``RecordingStream`` (never
the global one). Entity paths (other tools read them):

    world/robot/{nominal,actual,calibrated}   the arm through its DH frames, on the ``pose`` timeline
                                               (actual: the simulated world's frames, when the sidecar has them)
    world/tracker                              the tracker's placement
    world/measured, world/predicted/{nominal,calibrated}, world/error_arrows/{nominal,calibrated}
    convergence/<method>/{best,mean,pheromone,diversity}   on the ``iteration`` timeline (seed Fig. 3)
    errors/{before,after}/{x,y,z,abs}          per identification pose (seed Figs. 4-7), ``pose`` timeline
    errors/validation/{before,after}/{x,y,z,abs}           per held-out pose, ``validation_pose`` timeline
    params/<name>/{estimate,truth}             on the ``iteration`` timeline; params/final_error bar chart
    summary                                    Markdown: configuration, before/after table, identifiability

Added for reading the recording in the viewer (the paths above stay as they are):

    convergence/<method>/best_log10            log10 of the best eq.-(1) fitness, mm (rerun has no log axis)
    convergence/<method>/best_log10_bars       the same as a static bar chart, visible on every timeline
    params/final_error_by_unit/{lengths_mm,angles_mrad,not_identifiable}/<name>
                                               one named bar per parameter (identified minus true), static

The default blueprint opens on the ``pose`` timeline: the arm at the selected pose (the tracker,
metres away, is left out of the 3-D view so the arm fills it), the errors per pose before and
after on their own plots, the final parameter errors by unit, the summary; convergence and
parameter traces are on the ``iteration`` timeline, validation errors on ``validation_pose``.

A recording is kept in memory and written when it is closed, like every calsim output
(files/outputs.py), so a killed process leaves no file at the target path; a command that is
refused, fails or is interrupted (Ctrl-C) writes no recording, and ``calibrate`` / ``run`` write
theirs together with result.json.
"""

from __future__ import annotations

import uuid
import zlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from calsim.files import outputs
from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.models.robot import Robot
from calsim.optim.problem import Problem
from calsim.optim.result import Result

from . import recording_charts

COLORS = {"nominal": [150, 150, 150], "actual": [40, 160, 60], "calibrated": [240, 120, 20]}
AXIS_MM = 80.0  # length of the drawn frame axes
AXIS_COLORS = {"x": [230, 60, 60], "y": [60, 190, 60], "z": [70, 110, 240], "abs": [40, 40, 40]}  # error plots, as the frame axes
APP_ID = "calsim"


# the calibrated arm is the solid body; nominal and actual run inside it (hide it to see them): the
# models differ by well under a millimetre, which no drawing of a 1.4 m arm can show
LINK_RADIUS_MM = {"calibrated": 45.0, "nominal": 12.0, "actual": 12.0}
EYE_MM = ([1500.0, -1350.0, 1150.0], [350.0, 0.0, 500.0])  # camera position and target: the arm fills the view
PANELS = (rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"))


def _arm_view() -> rrb.Spatial3DView:
    return rrb.Spatial3DView(
        origin="world", contents=["+ $origin/**", "- $origin/tracker"], name="arm at the selected pose (scrub the pose timeline)",
        eye_controls=rrb.EyeControls3D(position=EYE_MM[0], look_target=EYE_MM[1], eye_up=[0.0, 0.0, 1.0]),
    )


def _series_view(name: str, paths: list[str], legend: bool = True) -> rrb.TimeSeriesView:
    """A time-series plot of ``paths``; no legend where the title keys the colours (it covered the curves)."""
    return rrb.TimeSeriesView(origin="/", contents=[f"+ /{p}" for p in paths] or ["- /**"], name=name, plot_legend=rrb.PlotLegend(corner="RightTop", visible=legend))


ERROR_KEY = "x red, y green, z blue, |e| black"  # the error plots' colours (AXIS_COLORS), in their titles instead of a legend


def compare_blueprint(methods: list[str], runs: int) -> rrb.Blueprint:
    """Compare: every run's convergence, coloured by method (see ``method_color``), best on a log scale."""
    paths = [f"convergence/{m}/run{r + 1}" for m in methods for r in range(runs)]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Tabs(
                _series_view("best eq.(1) fitness, log10 mm: one colour per method, every run", [f"{p}/best_log10" for p in paths]),
                _series_view("best eq.(1) fitness, mm", [f"{p}/best" for p in paths]),
                _series_view("population mean eq.(1) mm", [f"{p}/mean" for p in paths]),
            ),
            rrb.TextDocumentView(origin="summary", name="summary"),
            column_shares=[2, 1],
        ),
        rrb.TimePanel(timeline="iteration", state="collapsed"),
        *PANELS,
    )


PALETTE = ([31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189], [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207])


def method_color(method: str) -> list[int]:
    """A colour per method name, the same in every recording (registry order, else a hash of the name)."""
    from calsim.optim.registry import METHODS

    order = list(METHODS)
    index = order.index(method) if method in order else zlib.crc32(method.encode())
    return PALETTE[index % len(PALETTE)]


def blueprint(kind: str = "run", method: str | None = None, names: tuple[str, ...] = (), length_mask=None, dependent=frozenset()) -> rrb.Blueprint:
    """The layout a recording opens on (see the module docstring).

    ``method`` and the parameter ``names`` (with their ``length_mask`` and the ``dependent`` ones)
    are known once the identification has run; before that a generic layout is written.
    """
    if kind == "compare":
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.BarChartView(origin="convergence", name="best eq.(1) fitness, log10 mm, per iteration (every run)"),
                    rrb.TimeSeriesView(origin="convergence", name="convergence per method and run (iteration timeline)"),
                ),
                rrb.TextDocumentView(origin="summary", name="summary"),
                column_shares=[2, 1],
            ),
            rrb.TimePanel(timeline="iteration", state="collapsed"),
            *PANELS,
        )
    prefix = f"convergence/{method}" if method else "convergence"
    mask = np.ones(len(names), bool) if length_mask is None else np.asarray(length_mask, bool)
    lengths = [f"params/{n}/**" for n, m in zip(names, mask) if m]
    angles = [f"params/{n}/**" for n, m in zip(names, mask) if not m]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                _arm_view(),
                rrb.Tabs(
                    rrb.BarChartView(origin=f"{prefix}/best_log10_bars" if method else prefix, name="convergence: log10 of the best eq.(1) fitness (mm) per iteration",
                                     plot_legend=rrb.PlotLegend(visible=False)),
                    _series_view("best eq.(1) fitness, log10 mm (iteration timeline)", [f"{prefix}/best_log10"] if method else ["convergence/**"]),
                    _series_view("population mean eq.(1) mm (iteration timeline)", [f"{prefix}/mean"] if method else []),
                    _series_view("pheromone and diversity (iteration timeline)", [f"{prefix}/pheromone", f"{prefix}/diversity"] if method else []),
                ),
                rrb.TextDocumentView(origin="summary", name="summary"),
                row_shares=[5, 2, 3],
            ),
            rrb.Vertical(
                rrb.Tabs(
                    _series_view(f"errors before calibration, mm: {ERROR_KEY} (seed Figs. 4, 6)", ["errors/before/**"], legend=False),
                    _series_view(f"validation errors before, mm: {ERROR_KEY}", ["errors/validation/before/**"], legend=False),
                ),
                rrb.Tabs(
                    _series_view(f"errors after calibration, mm: {ERROR_KEY} (seed Figs. 5, 7)", ["errors/after/**"], legend=False),
                    _series_view(f"validation errors after, mm: {ERROR_KEY}", ["errors/validation/after/**"], legend=False),
                ),
                rrb.Tabs(
                    *(recording_charts.named_bars_view(group, int(pick.sum())) for group, pick in recording_charts.group_masks(names, mask, dependent).items()),
                    _series_view("length parameter estimates, mm (iteration timeline)", lengths),
                    _series_view("angle parameter estimates, rad (iteration timeline)", angles),
                ),
                row_shares=[3, 3, 4],
            ),
            column_shares=[1, 1],
        ),
        rrb.TimePanel(timeline="pose", state="collapsed"),
        *PANELS,
    )


@contextmanager
def recording(path: Path, kind: str = "run", recording_id: str | None = None, pending: dict | None = None):
    """Yield a RecordingStream whose content is written to ``path`` when the block ends.

    The stream records to memory and the bytes are written like every calsim output
    (files/outputs.py): whole or not at all, never over another writer's file, and a full disk
    is a clean error rather than a stalled file-writer thread. A block that ends with an
    exception (bad input, Ctrl-C, a failure) writes nothing: a refused or interrupted command
    leaves no recording. ``pending``: put {path: bytes} there instead of writing, for the caller
    to write together with its other outputs (``calibrate``: result.json and the recording
    appear together or not at all).
    """
    path = Path(path)
    outputs.check_target(path, "--rrd")
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id or str(uuid.uuid4()), send_properties=False)
    memory = rec.memory_recording()
    rec.send_blueprint(blueprint(kind), make_active=False, make_default=True)
    try:
        yield rec
    except BaseException:
        rec.disconnect()
        raise
    data = _close(rec, memory)
    if pending is None:
        outputs.write_files({path: data})
    else:
        pending[path] = data


def _close(rec, memory) -> bytes:
    rec.flush()
    data = memory.drain_as_bytes()
    rec.disconnect()
    return data


# ---------------------------------------------------------------- the world


def log_arm(rec, entity: str, robot: Robot, x_full: np.ndarray, q: np.ndarray, color, placement=None, arm_frames=None) -> None:
    """The arm as a line strip through its DH frame origins plus frame axes, one row per ``pose`` step.

    x_full: (4J,) DH errors; placement: (R, t, tool) putting the base frame into the measurement
    frame and the target in the flange (estimated frames), default identity and the robot's tool;
    arm_frames: (N, J+1, 4, 4) the frames to draw instead (any identification model's, Problem.arm_frames).
    """
    f = kinematics.frames(robot, x_full, q) if arm_frames is None else np.array(arm_frames)  # (N, J+1, 4, 4)
    rot, shift, tool = placement if placement is not None else (np.eye(3), np.zeros(3), robot.tool)
    f[..., :3, :3] = rot @ f[..., :3, :3]
    f[..., :3, 3] = f[..., :3, 3] @ rot.T + shift
    n, frames_per_pose = f.shape[0], f.shape[1]
    target = np.einsum("nij,j->ni", f[:, -1, :3, :3], tool) + f[:, -1, :3, 3]
    strips = np.concatenate([f[:, :, :3, 3], target[:, None, :]], axis=1)  # (N, J+2, 3)
    poses = [rr.TimeColumn("pose", sequence=np.arange(n))]
    rec.send_columns(f"{entity}/links", indexes=poses, columns=rr.LineStrips3D.columns(strips=list(strips)).partition(np.ones(n, int)))
    origins = np.repeat(f[:, :, :3, 3], 3, axis=1).reshape(-1, 3)
    axes = np.swapaxes(f[:, :, :3, :3], 2, 3).reshape(-1, 3) * AXIS_MM  # x, y, z axis of each frame
    rec.send_columns(
        f"{entity}/frames", indexes=poses,
        columns=rr.Arrows3D.columns(origins=origins, vectors=axes).partition(np.full(n, 3 * frames_per_pose)),
    )
    rgb = np.tile([[230, 40, 40], [40, 200, 40], [40, 80, 230]], (frames_per_pose, 1))
    radius = LINK_RADIUS_MM.get(entity.rsplit("/", 1)[-1], 9.0)  # thick tubes with round joints: a solid arm, not hairlines
    rec.log(f"{entity}/links", rr.LineStrips3D.from_fields(colors=[color], radii=[radius]), static=True)
    rec.log(f"{entity}/frames", rr.Arrows3D.from_fields(colors=rgb, radii=[4.0]), static=True)


def arrow_scale(errors_mm: np.ndarray, target_mm: float = 150.0) -> float:
    """A power of ten that draws the largest error arrow at up to ``target_mm``."""
    biggest = float(np.max(np.linalg.norm(errors_mm, axis=1), initial=0.0))
    return 1.0 if biggest <= 0 else float(10.0 ** np.floor(np.log10(target_mm / biggest)))


def log_inputs(rec, problem: Problem, dataset: Dataset) -> None:
    """What is known before identifying: measured points, tracker, nominal (and actual) arm."""
    robot = problem.robot
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/measured", rr.Points3D(dataset.points_mm, radii=[12.0], colors=[[30, 110, 230]]), static=True)
    tracker = dataset.meta.get("tracker")
    if tracker:
        pos = np.asarray(tracker["position_mm"], float)
        rec.log("world/tracker", rr.Boxes3D(centers=[pos], half_sizes=[[100.0, 100.0, 150.0]], colors=[[60, 60, 70]], labels=["laser tracker"]), static=True)
        rec.log("world/tracker_position_mm", rr.AnyValues(position_mm=pos.tolist()), static=True)
    zero = np.zeros(problem.n_params)
    log_arm(
        rec, "world/robot/nominal", robot, problem.dh_errors(zero), dataset.q, COLORS["nominal"],
        problem.frames.placement(problem.model, zero), problem.arm_frames(zero, dataset.q),
    )
    _log_predictions(rec, "nominal", problem, zero, dataset)
    world = dataset.true_world(robot)  # simulated data: the actual arm, placement errors included (models/world.py)
    if world is not None:
        log_arm(rec, "world/robot/actual", robot, world.dh_errors.reshape(-1), dataset.q, COLORS["actual"], arm_frames=world.frames(dataset.q))


def _log_predictions(rec, model: str, problem: Problem, x_full: np.ndarray, dataset: Dataset) -> None:
    predicted = problem.for_dataset(dataset).predict(x_full)
    rec.log(f"world/predicted/{model}", rr.Points3D(predicted, radii=[10.0], colors=[COLORS[model]]), static=True)
    scale = arrow_scale(dataset.points_mm - predicted)
    rec.log(
        f"world/error_arrows/{model}",
        rr.Arrows3D(
            origins=predicted, vectors=(dataset.points_mm - predicted) * scale, colors=[COLORS[model]], radii=[5.0],
            labels=[f"{model} error x{scale:g}"], show_labels=False,  # the nominal and calibrated labels sat on top of each other
        ),
        static=True,
    )


# ---------------------------------------------------------------- series


def send_series(rec, entity: str, timeline: str, values: np.ndarray, name: str | None = None, color=None) -> None:
    values = np.asarray(values, float)
    rec.send_columns(entity, indexes=[rr.TimeColumn(timeline, sequence=np.arange(len(values)))], columns=rr.Scalars.columns(scalars=values))
    rec.log(entity, rr.SeriesLines(names=name or entity.rsplit("/", 1)[-1], colors=None if color is None else [color]), static=True)


def log10_mm(values) -> np.ndarray:
    """log10 of a fitness in mm, floored at 1e-12 mm (an exact fit would be -inf)."""
    return np.log10(np.maximum(np.asarray(values, float), 1e-12))


def log_convergence(rec, prefix: str, result: Result) -> None:
    """convergence/<method>/...: best and mean eq.-(1) fitness, pheromone and diversity if present.

    A compare run (prefix ``convergence/<method>/run<k>``) is drawn in its method's colour and
    named after method and run; a single run gets the static bar chart of its log10 best too.
    """
    h = result.history
    parent, leaf = prefix.rsplit("/", 1)
    run = leaf[3:] if leaf.startswith("run") and leaf[3:].isdigit() else None
    method = parent.rsplit("/", 1)[-1]
    label, color = (f"{method} run {run} ", method_color(method)) if run else ("", None)
    send_series(rec, f"{prefix}/best", "iteration", h.best, f"{label}best eq.(1) mm", color)
    send_series(rec, f"{prefix}/best_log10", "iteration", log10_mm(h.best), f"{label}log10 best eq.(1) mm", color)
    if not run:
        rec.log(f"{prefix}/best_log10_bars", rr.BarChart(log10_mm(h.best), color=COLORS["calibrated"]), static=True)
    send_series(rec, f"{prefix}/mean", "iteration", h.mean, f"{label}population mean eq.(1) mm", color)
    if h.pheromone is not None:
        send_series(rec, f"{prefix}/pheromone", "iteration", h.pheromone, "pheromone")
    if h.diversity is not None:
        send_series(rec, f"{prefix}/diversity", "iteration", h.diversity, "diversity")


def log_errors(rec, prefix: str, timeline: str, problem: Problem, x_full: np.ndarray, dataset: Dataset) -> None:
    """<prefix>/{before,after}/{x,y,z,abs}: measured minus model per pose, mm."""
    on_data = problem.for_dataset(dataset)
    for stage, vector in (("before", np.zeros_like(x_full)), ("after", x_full)):
        err = dataset.points_mm - on_data.predict(vector)
        for axis, values in zip("xyz", err.T):
            send_series(rec, f"{prefix}/{stage}/{axis}", timeline, values, f"{stage} {axis} mm", AXIS_COLORS[axis])
        send_series(rec, f"{prefix}/{stage}/abs", timeline, np.linalg.norm(err, axis=1), f"{stage} |error| mm", AXIS_COLORS["abs"])


def log_parameters(rec, problem: Problem, result: Result, truth: np.ndarray | None, dependent: set[str]) -> None:
    """params/<name>/estimate over iterations (final value only where no trace exists), truth, bar chart.

    The parameters the data cannot identify are named in ``params`` (``not_identifiable``) and
    their estimate series carry "(not identifiable)" in their label.
    """
    names = problem.names
    if truth is not None:  # the truth covers the DH errors; estimated frames have none here
        truth = np.concatenate([truth, np.full(problem.n_params - truth.size, np.nan)])
    h = result.history
    if h.best_x is not None:
        trace, steps = h.best_x, np.arange(len(h.best_x))
    else:  # no per-iteration trace (SA): only the answer, at the last iteration, not a fake flat line
        trace, steps = result.x[None, :], np.array([max(len(h.best) - 1, 0)])
    iterations = [rr.TimeColumn("iteration", sequence=steps)]
    mask = problem.length_mask
    for k, name in enumerate(names):
        rec.send_columns(f"params/{name}/estimate", indexes=iterations, columns=rr.Scalars.columns(scalars=trace[:, k]))
        if truth is not None and np.isfinite(truth[k]):
            ends = [rr.TimeColumn("iteration", sequence=[0, max(len(h.best) - 1, 0)])]  # a constant: two points draw it
            rec.send_columns(f"params/{name}/truth", indexes=ends, columns=rr.Scalars.columns(scalars=[truth[k], truth[k]]))
        unit = "mm" if mask[k] else "rad"
        label = f"{name} (not identifiable)" if name in dependent else f"{name} estimate, {unit}"
        rec.log(f"params/{name}/estimate", rr.SeriesLines(names=label), static=True)
        if truth is not None and np.isfinite(truth[k]):
            rec.log(f"params/{name}/truth", rr.SeriesLines(names=f"{name} truth, {unit}", colors=[COLORS["actual"]]), static=True)
    rec.log("params", rr.AnyValues(not_identifiable=[n for n in names if n in dependent], units=["mm" if m else "rad" for m in mask]), static=True)
    if truth is not None:
        error = np.nan_to_num(result.x - truth)
        scaled = np.where(mask, error, error * 1000.0)  # angles in mrad so both fit one chart
        rec.log("params/final_error", rr.BarChart(scaled), static=True)
        rec.log("params/final_error_labels", rr.TextDocument(
            "Bars in parameter order (mm for lengths, mrad for angles): "
            + ", ".join(f"{k}: {n}{' (not identifiable)' if n in dependent else ''}" for k, n in enumerate(names))
        ), static=True)
        log_named_bars(rec, names, scaled, mask, dependent)


def log_named_bars(rec, names, values, length_mask, dependent) -> None:
    """params/final_error_by_unit/<group>/<name>: one bar per parameter, named by its entity, in its unit.

    Each bar is its own entity at its parameter's index, so the chart's legend names it; the
    parameters the data cannot identify go to a chart of their own (their error means nothing).
    """
    for k, (name, value, is_length) in enumerate(zip(names, values, length_mask)):
        unit = "mm" if is_length else "mrad"
        group = "not_identifiable" if name in dependent else ("lengths_mm" if is_length else "angles_mrad")
        leaf = f"{name}_{unit}" if group == "not_identifiable" else name
        rec.log(f"params/final_error_by_unit/{group}/{leaf}", rr.BarChart([value], abscissa=[k], color=PALETTE[k % len(PALETTE)]), static=True)
    recording_charts.log_named_charts(rec, names, values, length_mask, dependent, [PALETTE[k % len(PALETTE)] for k in range(len(names))])


def log_summary(rec, markdown: str) -> None:
    rec.log("summary", rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True)


def log_result(rec, problem: Problem, dataset: Dataset, result: Result, record, validation: Dataset | None, summary_md: str) -> None:
    """Everything the identification produced (``record``: its CalibrationRecord, optim/records.py); ``log_inputs`` has logged the rest."""
    dependent = set(record.not_identified) | set(record.identifiability.get("dependent", []))
    # the layout can now name the method's and the parameters' entities exactly
    rec.send_blueprint(blueprint("run", result.method, tuple(problem.names), problem.length_mask, frozenset(dependent)))
    log_arm(
        rec, "world/robot/calibrated", problem.robot, problem.dh_errors(result.x), dataset.q, COLORS["calibrated"],
        problem.frames.placement(problem.model, result.x), problem.arm_frames(result.x, dataset.q),
    )
    _log_predictions(rec, "calibrated", problem, result.x, dataset)
    log_convergence(rec, f"convergence/{result.method}", result)
    log_errors(rec, "errors", "pose", problem, result.x, dataset)
    if validation is not None:
        log_errors(rec, "errors/validation", "validation_pose", problem, result.x, validation)
    truth = dataset.true_error_table if problem.model.name == "dh" else None  # a DH truth names the dh model's entries only
    log_parameters(rec, problem, result, None if truth is None else truth.reshape(-1), dependent)
    log_summary(rec, summary_md)
