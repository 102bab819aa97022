"""Base and tool frames as extra parameter blocks of the identification model.

On a real laser tracker neither the robot base pose in the tracker's frame nor the target's
offset in the flange is known exactly. With ``base`` and/or ``tool`` estimated, the predicted
measurement of pose q is

    p(q) = R0 (R(r) f(q; dh + e, tool0 + dtool) + t) + t0        (mm)

f: the identification model's forward kinematics of the target (optim/idmodels; the ``dh``
model: models.kinematics), e: the model's parameters (the 4J DH errors for ``dh``),
dtool (3,): correction of the target offset in the flange frame (DH frame J), mm;
(R0, t0): the prior registration (robot base -> measurement frame), the identity when the data
are in the robot base frame as the dataset format says, else a rigid fit (``frame_model``);
(r, t): a small correction of it, applied in the robot base frame, with
R(r) = Rz(rz) Ry(ry) Rx(rx), r = (rx, ry, rz) rad, t = (x, y, z) mm.

The correction acts in the robot base frame, after the arm, so that at r = 0 a rotation rz is a
rotation about the base axis z0 exactly as dtheta1 is, and t_z a shift along z0 exactly as dd1
is: the identifiability analysis finds these two dependencies (and the tool offset's with the
last link's DH parameters) from the Jacobian columns, whatever R0 is.

The parameter vector is [e (P_model), base (6) if estimated, tool (3) if estimated], names
``<model's names>, base_x_mm, base_y_mm, base_z_mm, base_rx_rad, base_ry_rad, base_rz_rad,
tool_x_mm, tool_y_mm, tool_z_mm``. Methods that need kinematics take the identification model,
or a Robot, which stands for its ``dh`` model.

Several targets per pose (a plate of SMRs on the flange; the ``dh`` model only): the tool block
is then the plate's rigid placement error, 6 parameters ``tool_x_mm, tool_y_mm, tool_z_mm,
tool_rx_rad, tool_ry_rad, tool_rz_rad``: target k, nominally at o_k (DH frame J), is at
c + dt + R(r) (o_k - c), c the centroid of the nominal targets, dt the shift, R(r) the turn about
c (same convention as the base). A turn about another point is the same turn plus another shift,
so c fixes only the parameters' meaning, not the fit; the centroid keeps shift and turn apart.
Four of the six are the last link's DH errors again (the identifiability report names them); the
plate's tilt and shift that no DH error of link J can make are what the block adds.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calsim.models import kinematics
from calsim.models.error_sets import length_mask as dh_length_mask
from calsim.models.error_sets import param_names
from calsim.files.exceptions import InputError
from calsim.models.robot import Robot
from calsim.models.transforms import rotation, rotation_angles  # noqa: F401  (re-exported)

from .idmodels import SEVERAL_TARGETS, DHModel, ModelBase

BLOCKS = ("base", "tool")
BASE_NAMES = ("base_x_mm", "base_y_mm", "base_z_mm", "base_rx_rad", "base_ry_rad", "base_rz_rad")
TOOL_NAMES = ("tool_x_mm", "tool_y_mm", "tool_z_mm")
PLATE_ANGLE_NAMES = ("tool_rx_rad", "tool_ry_rad", "tool_rz_rad")  # the plate's turn, several targets only
BASE_LENGTHS = np.array([True, True, True, False, False, False])
# Search box of the frame corrections for bounded (swarm) identifiers; LM is unbounded.
BASE_BOUND_MM, BASE_BOUND_RAD, TOOL_BOUND_MM, PLATE_BOUND_RAD = 50.0, 0.05, 5.0, 0.05
# A data-derived prior registration only when the data are this far from the base frame (frame_model).
PRIOR_MIN_ANGLE_RAD, PRIOR_MIN_SHIFT_MM = 0.05, 100.0
_SKEW = np.array(  # [e_k]x for k = x, y, z
    [
        [[0, 0, 0], [0, 0, -1], [0, 1, 0]],
        [[0, 0, 1], [0, 0, 0], [-1, 0, 0]],
        [[0, -1, 0], [1, 0, 0], [0, 0, 0]],
    ],
    dtype=float,
)


def _model(robot_or_model) -> ModelBase:
    return DHModel(robot_or_model) if isinstance(robot_or_model, Robot) else robot_or_model


def parse_estimate(text: str | None) -> tuple[str, ...]:
    """'base,tool' -> ('base', 'tool'); '' / None / 'none' -> (). Unknown names are an InputError."""
    if text is None or text.strip().lower() in ("", "none", "dh"):
        return ()
    names = tuple(dict.fromkeys(p.strip().lower() for p in text.split(",") if p.strip()))
    unknown = [n for n in names if n not in BLOCKS]
    if unknown:
        raise InputError(f"cannot estimate {', '.join(unknown)}; choose from {', '.join(BLOCKS)} (e.g. --estimate base,tool)")
    return tuple(b for b in BLOCKS if b in names)


def rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid map target ~ R source + t of two (N, 3) point sets, mm.

    The SVD method of Arun, Huang & Blostein 1987 with Umeyama's 1991 reflection guard. When the
    points do not span a plane (N < 3, all equal, collinear), the rotation is undetermined and
    the identity is returned with the centroid shift: a prior, not an estimate.
    """
    source, target = np.asarray(source, float), np.asarray(target, float)
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    h = (source - cs).T @ (target - ct)
    u, s, vt = np.linalg.svd(h)
    if s.size < 2 or s[1] <= 1e-9 * max(s[0], 1e-300):
        return np.eye(3), ct - cs
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, ct - rot @ cs


@dataclass(frozen=True, eq=False)
class FrameModel:
    """Which frame blocks are estimated, and the prior registration they correct."""

    base: bool = False  # estimate the robot base pose in the measurement frame (6 parameters)
    tool: bool = False  # estimate the target offset in the flange frame (3 parameters; 6 for a plate)
    prior_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))  # R0, measurement <- base
    prior_translation_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))  # t0
    plate_targets_mm: np.ndarray | None = None  # (K, 3) nominal targets, DH frame J: tool is the plate's placement

    @property
    def plate(self) -> bool:
        return self.tool and self.plate_targets_mm is not None

    @property
    def plate_centre_mm(self) -> np.ndarray:
        """(3,) c, the centroid of the nominal targets the plate turns about, DH frame J, mm."""
        return np.asarray(self.plate_targets_mm, float).mean(axis=0)

    @property
    def tool_size(self) -> int:
        return 6 if self.plate else 3

    @property
    def estimated(self) -> tuple[str, ...]:
        return tuple(b for b in BLOCKS if getattr(self, b))

    @property
    def n_extra(self) -> int:
        return 6 * self.base + self.tool_size * self.tool

    @property
    def block_names(self) -> list[str]:
        """Names of the frame-block parameters only (they follow the model's)."""
        tool = list(TOOL_NAMES) + list(PLATE_ANGLE_NAMES) * self.plate
        return list(BASE_NAMES) * self.base + tool * self.tool

    @property
    def block_length_mask(self) -> np.ndarray:
        tool = np.arange(self.tool_size) < 3  # the shift in mm, a plate's turn in rad
        return np.concatenate([BASE_LENGTHS[: 6 * self.base], tool[: self.tool_size * self.tool]])

    def names(self, n_joints: int) -> list[str]:
        """The ``dh`` model's names followed by the blocks'."""
        return param_names(n_joints) + self.block_names

    def length_mask(self, n_joints: int) -> np.ndarray:
        """(P,) True where the parameter is a length in mm (``dh`` model + blocks)."""
        return np.concatenate([dh_length_mask(n_joints), self.block_length_mask])

    def bounds(self, n_joints: int, dh_lower: np.ndarray, dh_upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        half = np.concatenate(
            [np.where(BASE_LENGTHS, BASE_BOUND_MM, BASE_BOUND_RAD)[: 6 * self.base],
             np.array([TOOL_BOUND_MM] * 3 + [PLATE_BOUND_RAD] * 3)[: self.tool_size * self.tool]]
        )
        return np.concatenate([dh_lower, -half]), np.concatenate([dh_upper, half])

    def split(self, x: np.ndarray, n_joints: int, n_model: int | None = None):
        """(..., P) -> model part (..., P_model), base (..., 6) or None, tool correction (..., 3),
        (..., 6) for a plate, or None.

        P_model is ``n_model``, default 4 * n_joints (the ``dh`` model)."""
        x = np.asarray(x, dtype=float)
        k = m = 4 * n_joints if n_model is None else n_model
        base = x[..., k : k + 6] if self.base else None
        k += 6 * self.base
        tool = x[..., k : k + self.tool_size] if self.tool else None
        return x[..., :m], base, tool

    def placement(self, robot, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For one parameter vector: (R, t) measurement <- base, and the target in the flange (3,), mm
        (for a plate its centre c + dt).

        ``robot``: the identification model, or a Robot for the ``dh`` model."""
        model = _model(robot)
        robot = model.robot
        _, base, dtool = self.split(np.asarray(x, dtype=float).reshape(-1), robot.n_joints, model.n_params)
        rot, shift = (np.eye(3), np.zeros(3)) if base is None else (rotation(base[3:]), base[:3])
        if self.plate:
            tool = self.plate_centre_mm + dtool[:3]
        else:
            tool = robot.tool if dtool is None else robot.tool + dtool
        return self.prior_rotation @ rot, self.prior_rotation @ shift + self.prior_translation_mm, tool

    def predict(self, robot, x: np.ndarray, poses) -> np.ndarray:
        """Predicted measurements, mm: x (K, P) -> (K, N, 3); poses a PoseSet or (N, J) rad.

        ``robot``: the identification model, or a Robot for the ``dh`` model."""
        model = _model(robot)
        robot = model.robot
        x = np.atleast_2d(x)
        dh, base, dtool = self.split(x, robot.n_joints, model.n_params)
        pts = self._arm_points(model, dh, dtool, poses)
        if base is not None:
            pts = np.einsum("kij,knj->kni", rotation(base[:, 3:]), pts) + base[:, None, :3]
        return pts @ self.prior_rotation.T + self.prior_translation_mm

    def jacobian(self, robot, x: np.ndarray, q) -> np.ndarray:
        """(N, 3, P) derivative of the predicted measurements (mm) by the parameters (mm, rad).

        ``robot``: the identification model, or a Robot for the ``dh`` model; q (N, J) rad or a
        PoseSet (which keeps several-target rows' own targets)."""
        model = _model(robot)
        robot = model.robot
        x = np.asarray(x, dtype=float).reshape(-1)
        q = q if isinstance(q, kinematics.PoseSet) else np.atleast_2d(q)
        dh, base, dtool = self.split(x, robot.n_joints, model.n_params)
        if self.plate:  # the model's columns at each row's placed target (the dh model, frame_model)
            q = q if isinstance(q, kinematics.PoseSet) else kinematics.prepare_poses(robot, q)
            placed = replace(q, shift=self._plate_targets(robot, dtool[None], q)[0])
            blocks = [model.jacobian(dh, placed, np.zeros(3))]
        else:
            blocks = [model.jacobian(dh, q, robot.tool if dtool is None else robot.tool + dtool)]  # (N, 3, P_model), base frame
        rot = np.eye(3) if base is None else rotation(base[3:])
        if base is not None:
            pts = self._arm_points(model, dh[None], None if dtool is None else dtool[None], q)[0]  # (N, 3)
            rx, ry, rz = (rotation(base[3:] * m) for m in np.eye(3))  # elementary rotations
            # dR/drx = Rz Ry Rx [ex]x, dR/dry = Rz Ry [ey]x Rx, dR/drz = [ez]x Rz Ry Rx
            d_rot = (rot @ _SKEW[0], rz @ ry @ _SKEW[1] @ rx, _SKEW[2] @ rot)
            rot_cols = np.stack([pts @ d.T for d in d_rot], axis=2)  # (N, 3, 3)
            shift = np.broadcast_to(np.eye(3), (len(pts), 3, 3))
            blocks = [rot @ blocks[0], shift, rot_cols]
        if dtool is not None:
            flange = model.frames(dh, q)[:, -1, :3, :3]  # (N, 3, 3), base <- flange
            blocks.append(rot @ flange)
            if self.plate:  # d/dr_i of R(r) (o_n - c), turned into the base frame
                lever = robot.tool + q.shift - self.plate_centre_mm  # (N, 3)
                turn = rotation(dtool[3:])
                rx, ry, rz = (rotation(dtool[3:] * m) for m in np.eye(3))
                d_turn = (turn @ _SKEW[0], rz @ ry @ _SKEW[1] @ rx, _SKEW[2] @ turn)
                cols = np.stack([lever @ d.T for d in d_turn], axis=2)  # (N, 3, 3) in DH frame J
                blocks.append(rot @ flange @ cols)
        return self.prior_rotation @ np.concatenate(blocks, axis=2)

    def _plate_targets(self, robot: Robot, dtool: np.ndarray, poses: kinematics.PoseSet) -> np.ndarray:
        """(K, N, 3) each row's placed target c + dt + R(r) (o_n - c), DH frame J, mm; dtool (K, 6)."""
        centre = self.plate_centre_mm
        lever = robot.tool + poses.shift - centre  # o_n - c
        return centre + dtool[:, None, :3] + np.einsum("kij,nj->kni", rotation(dtool[:, 3:]), lever)

    def _arm_points(self, model: ModelBase, dh: np.ndarray, dtool: np.ndarray | None, poses) -> np.ndarray:
        """(K, N, 3) targets in the robot base frame, mm, for model parameters dh (K, P_model) and tool corrections dtool."""
        robot = model.robot
        if not self.plate:
            return model.positions(dh, poses, tool=robot.tool if dtool is None else robot.tool + dtool)
        poses = poses if isinstance(poses, kinematics.PoseSet) else kinematics.prepare_poses(robot, np.atleast_2d(poses))
        bare = replace(poses, shift=np.zeros_like(poses.shift))
        origin = model.positions(dh, bare, tool=np.zeros(3))  # flange origin (K, N, 3)
        axes = np.stack([model.positions(dh, bare, tool=e) - origin for e in np.eye(3)], axis=-1)  # (K, N, 3, 3)
        return origin + np.einsum("knij,knj->kni", axes, self._plate_targets(robot, dtool, poses))

    def describe(self, robot, x: np.ndarray) -> dict:
        """JSON-ready estimated frames for result.json (only the estimated blocks); ``robot`` as in ``predict``."""
        model = _model(robot)
        robot = model.robot
        _, base, dtool = self.split(np.asarray(x, float).reshape(-1), robot.n_joints, model.n_params)
        out: dict = {"estimated": list(self.estimated)}
        if base is not None:
            rot = self.prior_rotation @ rotation(base[3:])
            trans = self.prior_rotation @ base[:3] + self.prior_translation_mm
            out["base"] = {
                "meaning": "robot base pose in the measurement frame: p_measured = R p_base + t",
                "rotation": rot.tolist(),
                "rpy_deg": np.degrees(rotation_angles(rot)).tolist(),
                "translation_mm": trans.tolist(),
                "prior_rotation": self.prior_rotation.tolist(),
                "prior_translation_mm": self.prior_translation_mm.tolist(),
                "correction": dict(zip(BASE_NAMES, base.tolist())),
            }
        if dtool is not None and self.plate:
            turn = rotation(dtool[3:])
            centre = self.plate_centre_mm
            out["tool"] = {
                "meaning": "rigid placement of the target plate in DH frame J: target = c + t + R (nominal - c), c the nominal targets' centroid",
                "centre_mm": centre.tolist(),
                "translation_mm": dtool[:3].tolist(),
                "rotation": turn.tolist(),
                "rpy_deg": np.degrees(rotation_angles(turn)).tolist(),
                "offsets_mm": (centre + dtool[:3] + (self.plate_targets_mm - centre) @ turn.T).tolist(),
                "nominal_offsets_mm": np.asarray(self.plate_targets_mm, float).tolist(),
                "correction": dict(zip(TOOL_NAMES + PLATE_ANGLE_NAMES, dtool.tolist())),
            }
        elif dtool is not None:
            out["tool"] = {
                "offset_mm": (robot.tool + dtool).tolist(),
                "nominal_offset_mm": robot.tool.tolist(),
                "correction": dict(zip(TOOL_NAMES, dtool.tolist())),
            }
        return out


def frame_model(robot, estimate: tuple[str, ...], q_rad: np.ndarray, measured_mm: np.ndarray) -> FrameModel:
    """The model for the blocks in ``estimate``, with the prior registration the base block corrects.

    The prior is the identity (the data are in the robot base frame, as the dataset format says)
    unless the rigid fit of the nominal arm's points to the measurements turns by more than
    PRIOR_MIN_ANGLE_RAD or shifts by more than PRIOR_MIN_SHIFT_MM: data in the tracker's own frame,
    metres away and at any orientation. Then the fit is the prior, so that the local solver
    starts within reach. Below the thresholds the identity is kept because a prior computed from
    the data would make the base parameters' meaning (and their spread) depend on the noise.
    """
    base, tool = "base" in estimate, "tool" in estimate
    model = _model(robot)
    plate = distinct_targets(model.robot, q_rad) if tool else None
    if plate is not None and model.name not in SEVERAL_TARGETS:
        raise InputError(f"the target plate's tool block works with the dh model only (and its subset offsets); model {model.name!r} takes one target per pose")
    if not base:
        return FrameModel(base=False, tool=tool, plate_targets_mm=plate)
    q = q_rad if isinstance(q_rad, kinematics.PoseSet) else np.atleast_2d(q_rad)  # a PoseSet keeps per-row targets
    rot, trans = np.eye(3), np.zeros(3)
    if (q.n if isinstance(q, kinematics.PoseSet) else len(q)):
        nominal = model.positions(np.zeros(model.n_params), q)
        fit_rot, fit_trans = rigid_fit(nominal, measured_mm)
        angle = np.arccos(np.clip((np.trace(fit_rot) - 1) / 2, -1.0, 1.0))
        centre = nominal.mean(axis=0)
        shift = np.linalg.norm(fit_rot @ centre + fit_trans - centre)  # how far the fit moves the arm's points
        if angle > PRIOR_MIN_ANGLE_RAD or shift > PRIOR_MIN_SHIFT_MM:
            rot, trans = fit_rot, fit_trans
    return FrameModel(base=True, tool=tool, prior_rotation=rot, prior_translation_mm=trans, plate_targets_mm=plate)


def distinct_targets(robot: Robot, poses) -> np.ndarray | None:
    """(K, 3) the rows' distinct targets in order of appearance when there are K >= 2 (a plate), else None."""
    if not isinstance(poses, kinematics.PoseSet):
        return None
    _, first = np.unique(poses.shift, axis=0, return_index=True)
    return robot.tool + poses.shift[np.sort(first)] if len(first) >= 2 else None
