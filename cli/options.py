"""Parsing of option values shared by several commands (vectors, robots, error sets, noise, ranges)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import numpy as np
import typer

from calsim.models.campaign_arm import same_arm
from calsim.models.columns import Columns
from calsim.models.dataset import Dataset, read_dataset, read_sidecar, sidecar_path
from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM, error_set_rng, make_error_table, make_world
from calsim.files.exceptions import InputError
from calsim.files.limits import MAX_POSES, MAX_SEED, POSES_WHY
from calsim.models.robot import DEFAULT_ROBOT, Robot, load_robot, preset_names, robot_file, robot_ref
from calsim.sim.noise import NoiseModel
from calsim.sim.noise import noise_model as sim_noise_model

from .defaults import CALIBRATE_METHOD, DEFAULT_METHOD, QUIET_HELP

if TYPE_CHECKING:
    from calsim.sim.outliers import GrossErrors

MAX_VECTOR_MM = 100_000.0  # --tool-offset, --targets, --tracker-pos: coordinates within 100 m
MAX_OUTLIER_MM = 1000.0  # a gross error above 1 m is no tracker reading

JointColumnsOpt = Annotated[Optional[str], typer.Option(help="Joint columns of the CSV by name, 'a,b,...' in chain order (default: q1_deg..qJ_deg, else the robot's joint names).")]
PointColumnsOpt = Annotated[Optional[str], typer.Option(help="Point columns by name, 'x,y,z', several targets 'x1,y1,z1;x2,y2,z2;...' (default: x_mm,y_mm,z_mm, else x1_mm,y1_mm,z1_mm,...).")]
UnitsOpt = Annotated[str, typer.Option(help="Unit of the CSV's points and prismatic joints: mm (the format's) or m (converted).")]
AngleUnitsOpt = Annotated[str, typer.Option(help="Unit of the CSV's revolute joint columns: deg (the format's) or rad (converted).")]
TemperatureColumnOpt = Annotated[Optional[str], typer.Option(help="A column of each row's room temperature, deg C, for the +thermal model (default: a temperature_c column, when the file has one).")]
ThermalDriftOpt = Annotated[Optional[str], typer.Option(
    help="Thermal drift of the measured arm, ALPHA_PPM_PER_K:START_C:END_C (e.g. 12:20:24): every length follows a room temperature ramp over the poses; "
         "writes a temperature_c column.")]
SigmaColumnOpt = Annotated[Optional[str], typer.Option(help="A column of per-row measurement sigmas to carry (mm, or --units unless its name ends in _mm / _m); not used by the fit yet.")]
OrientationColumnsOpt = Annotated[Optional[str], typer.Option(help="The probe frame's Euler-angle columns (measurement_rx,measurement_ry,measurement_rz); weighted by --sigma-columns or --noise-mm + --orientation-noise-deg.")]
OrientationConventionOpt = Annotated[str, typer.Option(help="Euler convention of --orientation-columns as scipy's Rotation writes it: upper case intrinsic (XYZ), lower case extrinsic (xyz).")]
OrientationUnitsOpt = Annotated[str, typer.Option(help="Unit of the orientation columns and their sigmas: deg or rad.")]
SigmaColumnsOpt = Annotated[Optional[str], typer.Option(help="Six per-row standard-deviation columns of full-pose rows: x, y, z (--units), then the three angles (--orientation-units); they weight the fit.")]
OrientationNoiseOpt = Annotated[Optional[float], typer.Option(help="Orientation noise sigma per Euler angle, deg, weighting full-pose rows when no --sigma-columns are given (with --noise-mm).")]
FixOpt = Annotated[Optional[str], typer.Option(help="Hold the model's parameters matching these comma-separated glob patterns at nominal, e.g. 'dalpha*,dd6' (estimated base / tool frames stay free).")]
FreeOpt = Annotated[Optional[str], typer.Option(help="Search only the model's parameters matching these glob patterns (with --fix: free them again), e.g. 'dtheta*'.")]
ToolFrameOpt = Annotated[str, typer.Option(help="Frame of --tool-offset: dh (DH frame J) or flange (the manufacturer's, e.g. KUKA $TOOL / ROS tool0).")]


@dataclass(frozen=True)
class Limit:
    """The accepted range of a numeric option; ``why`` says where the bound comes from."""

    low: float
    high: float
    integer: bool = False
    low_open: bool = False  # the value must be strictly above ``low``
    why: str = ""


SEED_LIMIT = Limit(0, MAX_SEED, True, why="seeds are integers from 0 to 2**63 - 1")
POSES_LIMIT = Limit(1, MAX_POSES, True, why=POSES_WHY)
LIMITS = {  # parameter name -> range; option --name-with-dashes (check_ranges)
    "seed": SEED_LIMIT,
    "error_seed": SEED_LIMIT,
    "poses": POSES_LIMIT,
    "validation_poses": POSES_LIMIT,
    "select": POSES_LIMIT,
    "pool_size": POSES_LIMIT,
    "noise_mm": Limit(0, 1000.0, why="a noise sigma above 1 m describes no measurement"),
    "error_length_mm": Limit(0, 1000.0, why="a random length error above 1 m describes no robot"),
    "error_angle_rad": Limit(0, math.pi, why="angle errors are at most pi"),
    "bound_mm": Limit(0, 10000.0, low_open=True, why="the search box must be finite and positive"),
    "bound_rad": Limit(0, math.pi, low_open=True, why="the search box must be finite and positive"),
    "runs": Limit(1, 10_000, True, why="runs execute one after another"),
    "seeds": Limit(1, 10_000, True, why="seeded runs execute one after another"),
    "reps": Limit(2, 100_000, True, why="repetitions execute one after another"),
    "workers": Limit(1, 1024, True, why="one worker process per core is the useful maximum"),
    "dask_timeout_s": Limit(0, 3600.0, low_open=True, why="a timeout is a positive number of seconds"),
    "distance_mm": Limit(0, 100_000.0, low_open=True, why="the tracker stands within 100 m"),
    "angle_deg": Limit(0, 180.0),
    "offset_mm": Limit(0, 10_000.0),
    "tool_error_mm": Limit(0, 10_000.0),
    "payload_kg": Limit(0, 10_000.0, why="a payload above 10 t is no robot's"),
    "mass_scale": Limit(0, 1000.0, why="a factor above 1000 on the link masses describes no robot"),
    "encoder_step_deg": Limit(0, 10.0, why="an encoder step above 10 deg describes no robot joint"),
    "backlash_deg": Limit(0, 10.0, why="a backlash above 10 deg describes no robot joint"),
}


def check_range(option: str, value, limit: Limit) -> None:
    """InputError unless ``value`` is a finite number inside ``limit`` (integers for integer options)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if not math.isfinite(value):
        raise InputError(f"{option} must be a finite number, got {value}")
    if limit.integer and value != int(value):
        raise InputError(f"{option} must be an integer, got {value!r}")
    if value < limit.low or (limit.low_open and value <= limit.low):
        raise InputError(f"{option} must be {'above' if limit.low_open else 'at least'} {limit.low:g}, got {value!r}")
    if value > limit.high:
        high = f"{limit.high}" if limit.integer else f"{limit.high:g}"
        raise InputError(f"{option} must be at most {high}, got {value!r}" + (f" ({limit.why})" if limit.why else ""))


def check_ranges(values: dict) -> None:
    """Check every numeric parameter of a command that has a range in LIMITS (pass ``locals()``)."""
    for name, value in values.items():
        if name in LIMITS and value is not None:
            check_range("--" + ("from" if name == "pool_size" else name.replace("_", "-")), value, LIMITS[name])


def robot_inputs(robot: str | None, label: str = "--robot") -> list[tuple[str, Path]]:
    """The robot file among a command's inputs (none for a preset name)."""
    if not robot or robot in preset_names():
        return []
    return [(label, Path(robot_file(robot)))]


TipLinkOpt = Annotated[Optional[str], typer.Option("--tip-link", help="URDF robot: the link whose origin is measured, the end of the chain.")]
BaseLinkOpt = Annotated[Optional[str], typer.Option("--base-link", help="URDF robot: the chain's first link (default the URDF's root).")]


def robot_choice(robot: str | None, tip_link: str | None, base_link: str | None) -> str | None:
    """``--robot`` with ``--tip-link`` / ``--base-link`` as one robot reference (``FILE.urdf#tip=...``)."""
    if robot is None:
        if tip_link or base_link:
            raise InputError("--tip-link / --base-link need --robot FILE.urdf")
        return None
    return robot_ref(robot, tip_link, base_link)


def parse_vector(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{what} must be {n} comma-separated numbers, got {text!r}") from None
    if len(values) != n or not all(np.isfinite(values)):
        raise InputError(f"{what} must be {n} comma-separated finite numbers, got {text!r}")
    if max(abs(v) for v in values) > MAX_VECTOR_MM:
        raise InputError(f"{what} must lie within {MAX_VECTOR_MM:g} mm, got {text!r} (positions beyond 100 m describe no cell)")
    return values


def robot_with_tool(robot: str, tool_offset: str | None, tool_frame: str = "dh") -> Robot:
    """``tool_frame``: the frame ``tool_offset`` is given in, "dh" (DH frame J) or "flange" (the robot file's flange_rotation)."""
    loaded = load_robot(robot)
    if tool_offset is None:
        if tool_frame != "dh":
            raise InputError("--tool-frame names the frame of --tool-offset (or --targets); give --tool-offset too")
        return loaded
    return loaded.with_tool(parse_vector(tool_offset, 3, "--tool-offset"), tool_frame_of(loaded, tool_frame))


def tool_frame_of(robot: Robot, tool_frame: str) -> str:
    """A URDF robot's offsets are in its tip link's frame (``flange``): DH frame J is calsim's construction."""
    return "flange" if robot.links[1] else tool_frame


def dataset_robot(robot: str | None, dataset, source) -> str:
    """The robot of a dataset (or of its sidecar content, a dict): --robot, else the sidecar's; a --robot that disagrees with the sidecar is refused.

    A sidecar's robot is a preset name or a path (as given to ``simulate``, else beside the sidecar).
    Two robots agree when they describe the same arm (``same_arm``).
    """
    named = (dataset if isinstance(dataset, dict) else dataset.meta).get("robot")
    if not named:
        return robot or DEFAULT_ROBOT
    candidates = [str(named)] if str(named) in preset_names() or Path(robot_file(named)).is_absolute() else [str(named), str(sidecar_path(source).parent / named)]
    found = next((c for c in candidates if c in preset_names() or Path(robot_file(c)).is_file()), None)
    if robot is None:
        if found is None:
            raise InputError(f"{sidecar_path(source)}: names robot {named!r}, which is neither a preset nor a file; give --robot")
        return found
    if found is not None and not same_arm(load_robot(found), load_robot(robot)):
        raise InputError(
            f"--robot {robot} disagrees with the robot {named!r} of {sidecar_path(source)} (a different DH geometry); "
            "leave out --robot to use the sidecar's, or fix the sidecar"
        )
    return robot


def column_spec(joint_columns: str | None = None, point_columns: str | None = None, units: str = "mm", angle_units: str = "deg", sigma_column: str | None = None,
                temperature_column: str | None = None) -> Columns:
    """The column options of a command that reads measurement files (models/columns.py)."""
    return Columns.parse(joint_columns, point_columns, units, angle_units, sigma_column, temperature_column)


def read_measurements(path: Path, robot: str | None, columns: Columns, targets: str | None = None, tool_frame: str = "dh", load=load_robot) -> Dataset:
    """A measurement CSV read by column names against its robot (--robot, else the sidecar's).

    The sidecar is read first: it may name the robot, whose joint count, prismatic joints and
    joint names the columns are matched with. ``targets`` (--targets 'x,y,z;...', in
    ``tool_frame``): the offsets of a file's several point groups when its sidecar has none.
    ``load(name) -> Robot``: how the robot is built from its name (a URDF chain needs its tip link).
    """
    meta = read_sidecar(path)
    if "robot" in meta and not isinstance(meta["robot"], str):
        raise InputError(f"{sidecar_path(path)}: robot must be a preset name or a path")
    chain = load(dataset_robot(robot, meta, path))
    offsets = None if targets is None else parse_targets(targets, chain, tool_frame)
    return read_dataset(path, robot=chain, columns=columns, targets_mm=offsets)


def parse_targets(text: str, robot: Robot, tool_frame: str = "dh") -> np.ndarray:
    """``--targets "x,y,z;x,y,z;..."``: (K, 3) target offsets (K >= 2), given in ``tool_frame``, as DH frame J, mm."""
    parts = [p for p in text.split(";") if p.strip()]
    if len(parts) < 2:
        raise InputError(f"--targets needs at least two 'x,y,z' offsets separated by ';', got {text!r} (one target: --tool-offset)")
    frame = tool_frame_of(robot, tool_frame)
    return np.array([robot.tool_in_dh(np.array(parse_vector(p, 3, "each --targets entry")), frame) for p in parts])


def robot_for_dataset(robot: str | None, tool_offset: str | None, dataset, source, tool_frame: str = "dh") -> Robot:
    """The nominal robot for a dataset: tool offset from the option, else the sidecar (DH frame J), else the robot file.

    ``robot`` None: the sidecar's robot (``dataset_robot``).
    """
    arm = robot_with_tool(dataset_robot(robot, dataset, source), tool_offset, tool_frame)
    if tool_offset is not None and dataset.n_targets > 1:
        raise InputError(f"{source}: measures {dataset.n_targets} targets per pose, whose offsets its sidecar's tool_offsets_mm gives; drop --tool-offset")
    if tool_offset is None and "tool_offset_mm" in dataset.meta:
        arm = arm.with_tool(dataset.meta["tool_offset_mm"])
    if dataset.n_joints != arm.n_joints:
        raise InputError(f"{source}: has {dataset.n_joints} joint columns, robot {arm.name} has {arm.n_joints} joints")
    return arm


def _check_error_options(error_seed: int, length_mm: float | None, angle_rad: float | None) -> None:
    check_range("--error-seed", error_seed, SEED_LIMIT)
    for option, value in (("--error-length-mm", length_mm), ("--error-angle-rad", angle_rad)):
        if value is not None:
            check_range(option, value, LIMITS[option[2:].replace("-", "_")])


def error_table(name: str, robot: Robot, error_seed: int, length_mm: float | None, angle_rad: float | None):
    _check_error_options(error_seed, length_mm, angle_rad)
    rng = error_set_rng(error_seed)
    return make_error_table(
        name,
        robot.n_joints,
        rng=rng,
        length_mm=SEED_LENGTH_MM if length_mm is None else length_mm,
        angle_rad=SEED_ANGLE_RAD if angle_rad is None else angle_rad,
    )


def error_world(name: str, robot: Robot, error_seed: int, length_mm: float | None, angle_rad: float | None):
    """The actual arm (a World) of any error set, ``realistic`` included."""
    _check_error_options(error_seed, length_mm, angle_rad)
    return make_world(
        name,
        robot,
        seed=error_seed,
        length_mm=SEED_LENGTH_MM if length_mm is None else length_mm,
        angle_rad=SEED_ANGLE_RAD if angle_rad is None else angle_rad,
    )


def budget(text: str) -> int | None:
    """``--budget``: a number of fitness evaluations, or ``paper`` for the configured 200 x 200 iterations (None)."""
    if text.strip().lower() == "paper":
        return None
    try:
        value = int(text)
    except ValueError:
        raise InputError(f"--budget must be a whole number of fitness evaluations or 'paper', got {text!r}") from None
    if value < 1:
        raise InputError(f"--budget must be at least 1, got {value}")
    from calsim.optim.budget import check_budget_limit

    check_budget_limit(value, "--budget")
    return value


NOISE_HELP = "Isotropic noise sigma per axis, mm (0: noise-free). Default: the laser-tracker model."


def noise_model(model: str | None, sigma_mm: float | None) -> NoiseModel:
    """``--noise-model`` / ``--noise-mm`` to a noise model (sim.noise.noise_model's rule)."""
    if sigma_mm is not None:
        check_range("--noise-mm", sigma_mm, LIMITS["noise_mm"])
    return sim_noise_model(model, sigma_mm)


def parse_outliers(text: str | None) -> GrossErrors | None:
    """``--outliers FRACTION[:SIZE_MM]``, with displacements of at most MAX_OUTLIER_MM."""
    if text is None:
        return None
    from calsim.sim.outliers import GrossErrors  # imported when asked: `calsim --help` needs no outlier model

    gross = GrossErrors.parse(text)
    if gross.size_mm[1] > MAX_OUTLIER_MM:
        raise InputError(f"--outliers size must be at most {MAX_OUTLIER_MM:g} mm, got {text!r} (a gross error above 1 m is no tracker reading)")
    return gross


GEAR_HELP = ("Gear (transmission) cyclic error, JOINT:A1_MRAD[:PHASE1_DEG[:A2_MRAD[:PHASE2_DEG]]] per joint, comma-separated: "
             "A1 sin(q + phase1) + A2 sin(2q + phase2) added to the link angle (docs/world.md); e.g. 2:0.05,3:0.05.")


def gear_effects(text: str | None, n_joints: int):
    """``--gear-error`` to the JointEffects of a gear-error world, or None."""
    if text is None:
        return None
    from calsim.sim.joint_effects import GearError, JointEffects  # MuJoCo-side: only when asked

    return JointEffects(gear_error=GearError.parse(text, n_joints))


RidgeOpt = Annotated[Optional[str], typer.Option(help="Ridge towards the nominal model: auto (chosen by cross-validation), none, or lambda >= 0 (docs/identification.md); default none, auto with --model auto. Needs --method lm.")]
CvOpt = Annotated[str, typer.Option("--cv", help="Cross-validation of --model auto / --ridge auto: a number of folds (>= 2) or loo (leave-one-out).")]

# options `calibrate` and `run` share (declared once; cli/calibrate_cmd.py)
# the two commands' defaults differ on purpose (issue 26): calibrate fits the user's data by least squares, run studies the paper's swarm
CalibrateMethodOpt = Annotated[Optional[str], typer.Option(
    "--method", help=f"Identification method (see `calsim methods`; default {CALIBRATE_METHOD}: least squares, the best held-out result "
    "for a least-squares model; global methods such as pso-aco run when asked).")]
RunMethodOpt = Annotated[Optional[str], typer.Option(
    "--method", help=f"Identification method (see `calsim methods`; default {DEFAULT_METHOD}, the paper's subject; lm with --model auto or --ridge).")]
BudgetOpt = Annotated[str, typer.Option(help="Fitness evaluations for a global method (default 40000 = the seed's 200 x 200), or 'paper': its configured iterations whatever they cost.")]
MjcfOpt = Annotated[Optional[Path], typer.Option("--export-mjcf", help="Also write the calibrated arm as MJCF (full precision; compliance as joint stiffness).")]
RobustOpt = Annotated[bool, typer.Option("--robust", help="Tolerate gross measurement errors (lm -> lm-robust) and report the poses discounted.")]
UrdfOpt = Annotated[Optional[Path], typer.Option("--export-urdf", help="Also write the calibrated arm as URDF (world -> base_link ... tool0; no compliance).")]
ModelOpt = Annotated[str, typer.Option(help="Identification model <geometric>[+compliance] (see `calsim models`), or auto: the simplest model within one standard error of the best cross-validation score (docs/models.md).")]
PayloadOpt = Annotated[Optional[float], typer.Option(help="+compliance: payload on the flange, kg (default: the data's joint_effects - the sidecar's, or the simulated world's with run - else 0).")]
MassScaleOpt = Annotated[float, typer.Option(help="+compliance: factor on the robot file's link masses the model assumes.")]
ComplianceJointsOpt = Annotated[Optional[str], typer.Option(help="+compliance: joints with a compliance, e.g. '2,3,5' (default all).")]
QuietOpt = Annotated[bool, typer.Option(help=QUIET_HELP)]
