"""The identification problem: a nominal robot, an identification model and a dataset, nothing
from the simulator.

Parameters are the model's vector (optim/idmodels; the default ``dh`` model: the 4J DH errors in
docs/design.md order), followed by the frame blocks of ``frames`` when the base and/or tool
frames are estimated too (optim/frames.py). An identifier searches only the free ones (``free``
mask; ``--fix`` / ``--free`` patterns, optim/selection.py) inside box bounds; ``full`` puts a free-parameter batch back into the P-vector. Every
objective is vectorised over batches of shape (K, F).

With full-pose rows (a dataset with orientation columns, ``full_pose`` set; optim/full_pose.py)
``residuals`` / ``jacobian`` are the whitened (6N,) stack [positions; orientations] and, with the
tool estimated, the probe's turn ``tool_rx_rad, tool_ry_rad, tool_rz_rad`` follows the frame
blocks; ``fitness``, ``predict``, ``position_errors`` and ``position_jacobian`` stay in mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from calsim.models import kinematics
from calsim.models.dataset import Dataset
from calsim.models.error_sets import SEED_ANGLE_RAD, SEED_LENGTH_MM, length_mask
from calsim.files.exceptions import InputError
from calsim.models.robot import Robot

from . import full_pose as fp
from .frames import FrameModel, frame_model
from .selection import describe as describe_selection
from .selection import free_mask
from .idmodels import DEFAULT_MODEL, SEVERAL_TARGETS, DHModel, ModelBase, get_model
from .idmodels.base import bind_rows, select_rows


JACOBIAN_CHUNK = 2048  # poses per Jacobian pass on large campaigns (``Problem.jacobian``)


def default_bounds(n_joints: int, length_mm: float = SEED_LENGTH_MM, angle_rad: float = SEED_ANGLE_RAD):
    """The seed's search box: +-0.25 mm on lengths, +-0.05 rad on angles. Returns (lower, upper), (4J,)."""
    half = np.where(length_mask(n_joints), length_mm, angle_rad)
    return -half, half


def check_joint_units(robot: Robot, dataset: Dataset) -> None:
    """A prismatic joint's column must be mm (``qi_mm``), a revolute one's degrees: never guessed."""
    if dataset.joint_units == robot.joint_units:
        return
    i = next(k for k, (a, b) in enumerate(zip(dataset.joint_units, robot.joint_units)) if a != b)
    kind = "prismatic (mm of travel)" if robot.joint_units[i] == "mm" else "revolute (degrees)"
    raise InputError(
        f"joint {i + 1} ({robot.joint_names[i]}) of robot {robot.name} is {kind}, but the data give it in "
        f"{dataset.joint_units[i]} (column q{i + 1}_{dataset.joint_units[i]}; expected q{i + 1}_{robot.joint_units[i]})"
    )


@dataclass(frozen=True, eq=False)
class Problem:
    robot: Robot  # nominal robot, including the tool offset
    poses: kinematics.PoseSet
    measured: np.ndarray  # (N, 3) measured target positions, mm
    free: np.ndarray  # (P,) bool, parameters the identifier may change
    lower: np.ndarray  # (P,) search bounds
    upper: np.ndarray
    frames: FrameModel = field(default_factory=FrameModel)  # extra base / tool parameter blocks
    model: ModelBase | None = None  # identification model (optim/idmodels); None: the dh model of ``robot``
    selection: dict = field(default_factory=dict)  # --fix / --free patterns and the names they fixed (optim/selection.py)
    full_pose: fp.FullPoseTerms | None = None  # orientation rows: residuals and Jacobian whitened, [3N positions; 3N angles] (optim/full_pose.py)

    def __post_init__(self):
        if self.model is None:
            object.__setattr__(self, "model", DHModel(self.robot))

    @classmethod
    def from_dataset(
        cls, robot: Robot, dataset: Dataset, *, bounds=None, free=None, fix=None, estimate: tuple[str, ...] = (), model: str | ModelBase = DEFAULT_MODEL, **model_options
    ) -> Problem:
        """``estimate``: frame blocks identified with the model, a subset of ('base', 'tool').

        ``fix`` / ``free``: glob patterns over the model's parameter names ('dalpha*,dd6' or a list;
        optim/selection.py); the fixed ones stay at nominal (0) for every identifier, the frame
        blocks stay free. ``free`` may also be a (P,) bool mask (no ``fix`` then).

        ``model``: a registered name (optim/idmodels, e.g. 'dh-hayati+compliance') or a built model;
        ``model_options`` go to ``ModelSpec.build`` (payload_kg, payload_com_mm, mass_scale,
        compliance_joints; the dataset's sidecar is passed as ``meta``). ``bounds``: (lower, upper)
        of the model's P entries (frame blocks appended) or of all entries; default the model's.
        """
        if dataset.n_joints != robot.n_joints:
            raise InputError(f"dataset has {dataset.n_joints} joints, robot {robot.name} has {robot.n_joints}")
        if robot.calibration is not None:
            raise InputError(f"robot {robot.name} carries a [calibration] table (base, frame placements, compliance) that no "
                             "identification model reads; calibrate from the nominal robot (its result exports the whole arm)")
        check_joint_units(robot, dataset)
        if isinstance(model, str):
            model = get_model(model).build(robot, meta=dataset.meta, **model_options)
        model = bind_rows(model, dataset)  # per-row conditions (+thermal's temperatures); other models unchanged
        if dataset.targets_mm is not None and model.name not in SEVERAL_TARGETS:
            raise InputError(f"several targets per pose work with the dh model only (and its subset offsets); model {model.name!r} takes one target per pose")
        points = np.asarray(dataset.points_mm, float)
        poses = kinematics.prepare_poses(robot, dataset.q, dataset.targets_mm)  # several targets: a row per (pose, target)
        frames = frame_model(model, tuple(estimate), poses, points) if estimate else FrameModel()
        terms = _full_pose_terms(model, frames, dataset, poses, "tool" in estimate)
        extra = 0 if terms is None else terms.n_extra
        lower, upper = model.default_bounds() if bounds is None else (np.asarray(b, float) for b in bounds)
        if lower.size == model.n_params and frames.n_extra:
            lower, upper = frames.bounds(robot.n_joints, lower, upper)
        if extra and lower.size == model.n_params + frames.n_extra:  # the probe's orientation correction
            lower, upper = np.append(lower, [-fp.TOOL_ROTATION_BOUND_RAD] * 3), np.append(upper, [fp.TOOL_ROTATION_BOUND_RAD] * 3)
        n_params = model.n_params + frames.n_extra + extra
        selection = {}
        if fix is not None or isinstance(free, str) or (free is not None and np.asarray(free).dtype.kind in "UO"):
            free_patterns = free
            free = free_mask(model.names, frames.n_extra + extra, fix, free_patterns)
            selection = describe_selection(model.names, free, fix, free_patterns)
        free = np.ones(n_params, bool) if free is None else np.array(free, bool)  # a copy: the caller's mask may change later
        free.setflags(write=False)  # Problem caches figures of it (_all_free)
        if lower.shape != (n_params,) or upper.shape != (n_params,) or free.shape != (n_params,):
            raise InputError(f"bounds and free mask must have {n_params} entries")
        if not np.all(lower <= 0) or not np.all(upper >= 0) or not np.all(lower < upper):
            raise InputError("search bounds must contain zero (the nominal robot) and have lower < upper")
        return cls(robot, poses, points, free, lower, upper, frames, model, selection, terms)

    def for_dataset(self, dataset: Dataset) -> Problem:
        """The same model (robot, frame blocks and their prior registration) on other data, e.g. held-out poses."""
        if dataset.n_joints != self.robot.n_joints:
            raise InputError(f"dataset has {dataset.n_joints} joints, robot {self.robot.name} has {self.robot.n_joints}")
        check_joint_units(self.robot, dataset)
        poses = kinematics.prepare_poses(self.robot, dataset.q, dataset.targets_mm)
        terms = self.full_pose
        if terms is not None:  # the same probe orientation prior on the other rows
            if dataset.pose is None:
                raise InputError("the calibration was fitted on full-pose rows; the held-out file needs the same orientation columns")
            terms = _full_pose_terms(self.model, self.frames, dataset, poses, terms.estimate_tool, terms.tool_rotation)
        return replace(self, poses=poses, measured=np.asarray(dataset.points_mm, float), full_pose=terms, model=bind_rows(self.model, dataset))

    @cached_property
    def n_params(self) -> int:
        return self.model.n_params + self.frames.n_extra + (0 if self.full_pose is None else self.full_pose.n_extra)

    @property
    def n_residuals(self) -> int:
        """Rows of ``residuals``: 3 per measured point, 6 per full-pose row."""
        return 3 * self.n_poses * (1 if self.full_pose is None else 2)

    @cached_property
    def _all_free(self) -> bool:
        return bool(self.free.all())

    @property
    def n_model(self) -> int:
        """Entries of the identification model's own vector (the frame blocks follow)."""
        return self.model.n_params

    @property
    def n_free(self) -> int:
        return int(self.free.sum())

    @property
    def names(self) -> list[str]:
        extra = [] if self.full_pose is None or not self.full_pose.n_extra else list(fp.TOOL_ROTATION_NAMES)
        return list(self.model.names) + self.frames.block_names + extra

    @property
    def length_mask(self) -> np.ndarray:
        """(P,) True where the parameter is a length in mm, False otherwise (rad, compliance units)."""
        extra = np.zeros(0 if self.full_pose is None else self.full_pose.n_extra, bool)
        return np.concatenate([self.model.length_mask, self.frames.block_length_mask, extra])

    @property
    def n_poses(self) -> int:
        return self.poses.n

    @property
    def free_lower(self) -> np.ndarray:
        return self.lower[self.free]

    @property
    def free_upper(self) -> np.ndarray:
        return self.upper[self.free]

    def full(self, x_free: np.ndarray) -> np.ndarray:
        """(..., F) free parameters -> (..., P) error vectors, zeros elsewhere."""
        x_free = np.asarray(x_free, dtype=float)
        if self._all_free and x_free.shape[-1:] == (self.n_params,):  # the same numbers without the scatter (every fitness call)
            return x_free.copy()
        out = np.zeros(x_free.shape[:-1] + (self.n_params,))
        out[..., self.free] = x_free
        return out

    def dh_errors(self, x_full: np.ndarray) -> np.ndarray:
        """(..., 4J) the DH part of full parameter vectors (``dh`` model; see ``model_part`` otherwise)."""
        return np.asarray(x_full, dtype=float)[..., : self.robot.n_params]

    def model_part(self, x_full: np.ndarray) -> np.ndarray:
        """(..., P_model) the identification model's entries of full parameter vectors."""
        return np.asarray(x_full, dtype=float)[..., : self.n_model]

    def arm_frames(self, x_full: np.ndarray, q_rad: np.ndarray | None = None) -> np.ndarray:
        """(N, J+1, 4, 4) the model's frames 0..J in the robot base frame at x (P,), for drawing."""
        return self.model.frames(self.model_part(np.asarray(x_full, float).reshape(-1)), self.poses.q if q_rad is None else q_rad)

    def predict(self, x_full: np.ndarray) -> np.ndarray:
        """Predicted measurements, mm: (K, P) -> (K, N, 3), (P,) -> (N, 3)."""
        x_full = np.asarray(x_full, dtype=float)
        if self.full_pose is not None and self.full_pose.n_extra:
            x_full = x_full[..., : -self.full_pose.n_extra]  # the probe's orientation does not move its point
        if not self.frames.n_extra:
            return self.model.positions(x_full, self.poses)
        out = self.frames.predict(self.model, x_full, self.poses)
        return out[0] if x_full.ndim == 1 else out

    def fitness(self, x_free: np.ndarray) -> np.ndarray:
        """Seed eq. (1), mm: (K, F) -> (K,), or (F,) -> float."""
        if not self.frames.n_extra:  # the dh model: the compiled fused loop
            return self.model.fitness(self.full(x_free), self.poses, self.measured)
        return np.linalg.norm(self.predict(self.full(x_free)) - self.measured, axis=-1).sum(axis=-1)

    def residuals(self, x_full: np.ndarray) -> np.ndarray:
        """(3N,) predicted minus measured, mm, for one full error vector.

        Full-pose rows: (6N,) dimensionless, the whitened positions then the whitened orientations (optim/full_pose.py).
        """
        if self.full_pose is not None:
            return self._full_pose_residuals(np.asarray(x_full, float).reshape(-1))
        return (self.predict(x_full) - self.measured).reshape(-1)

    def jacobian(self, x_full: np.ndarray) -> np.ndarray:
        """(3N, P) d residuals / d error vector.

        A large campaign is taken JACOBIAN_CHUNK poses at a time: the model's per-pose temporaries
        (4x4 frames of every link) then stay a few MB whatever N, and each row is the same
        per-pose arithmetic. Up to JACOBIAN_CHUNK poses (every shipped case) one call, as before.
        """
        if self.full_pose is not None:
            return self._full_pose_jacobian(np.asarray(x_full, float).reshape(-1))
        if self.n_poses <= JACOBIAN_CHUNK:
            return self._jacobian_rows(x_full, self.poses)
        out = np.empty((self.n_poses, 3, self.n_params))
        for start in range(0, self.n_poses, JACOBIAN_CHUNK):
            part = slice(start, start + JACOBIAN_CHUNK)
            out[part] = self._jacobian_rows(x_full, self._chunk(part), select_rows(self.model, part)).reshape(-1, 3, self.n_params)
        return out.reshape(-1, self.n_params)

    def _chunk(self, part: slice) -> kinematics.PoseSet:
        return kinematics.PoseSet(self.poses.q[part], self.poses.cos[part], self.poses.sin[part], self.poses.shift[part])

    def _jacobian_rows(self, x_full: np.ndarray, poses: kinematics.PoseSet, model: ModelBase | None = None) -> np.ndarray:
        model = self.model if model is None else model  # a chunk's rows: the model bound to them
        if not self.frames.n_extra:
            return model.jacobian(x_full, poses).reshape(-1, self.n_params)
        return self.frames.jacobian(model, x_full, poses).reshape(-1, self.n_params)

    @cached_property
    def nominal_jacobian(self) -> np.ndarray:
        """(3N, P) the Jacobian at the nominal model (x = 0), read-only, computed once per problem.

        The checks, the identifiable basis, the uncertainty's quantities and the identifiable
        error are all judged there; on a large campaign each evaluation is a pass over every pose.
        """
        jac = self.jacobian(np.zeros(self.n_params))
        jac.flags.writeable = False
        return jac

    def jacobian_at(self, q_rad: np.ndarray, x_full: np.ndarray | None = None) -> np.ndarray:
        """(M, 3, P) Jacobian of this model at other joint configurations q_rad (M, J), at x (default 0)."""
        x = np.zeros(self.n_params) if x_full is None else np.asarray(x_full, float)
        q = np.asarray(q_rad, float).reshape(-1, self.robot.n_joints)
        if len(q) == 0:
            return np.zeros((0, 3, self.n_params))
        if self.full_pose is not None:
            return self._position_jacobian(x, q)
        model = select_rows(self.model, None)  # poses without a measurement: at the reference conditions (+thermal: T0)
        if not self.frames.n_extra:
            return model.jacobian(x, q)
        return self.frames.jacobian(model, x, q)

    def position_jacobian(self, x_full: np.ndarray) -> np.ndarray:
        """(N, 3, P) d predicted points (mm) / d parameters: ``jacobian`` reshaped, unwhitened for full-pose rows."""
        if self.full_pose is not None:
            return self._position_jacobian(np.asarray(x_full, float).reshape(-1), self.poses)
        return self.jacobian(x_full).reshape(self.n_poses, 3, -1)

    def position_errors(self, x_full: np.ndarray) -> np.ndarray:
        """(N,) |predicted - measured| per pose, mm."""
        if self.full_pose is not None:
            return np.linalg.norm(self.predict(x_full) - self.measured, axis=-1)
        return np.linalg.norm(self.residuals(x_full).reshape(-1, 3), axis=1)

    # full-pose rows (optim/full_pose.py): the orientation part of the problem

    def _split_pose(self, x: np.ndarray):
        """One full vector -> (model part, base correction (6,) or None, tool point (3,), probe turn w (3,) or None)."""
        n_extra = self.full_pose.n_extra
        model_x, base, dtool = self.frames.split(x[: x.size - n_extra], self.robot.n_joints, self.n_model)
        tool = self.robot.tool if dtool is None else self.robot.tool + dtool
        return model_x, base, tool, (x[x.size - n_extra :] if n_extra else None)

    def _base_rotation(self, base) -> np.ndarray:
        return self.frames.prior_rotation if base is None else self.frames.prior_rotation @ fp.rotation(base[3:])

    def predicted_rotations(self, x_full: np.ndarray) -> np.ndarray:
        """(N, 3, 3) predicted probe frames, measurement frame <- probe (full-pose rows only)."""
        model_x, base, _, w = self._split_pose(np.asarray(x_full, float).reshape(-1))
        flange = self.model.frames(model_x, self.poses)[:, -1, :3, :3]
        return fp.predicted_rotations(self.full_pose, flange, self._base_rotation(base), w)

    def probe_rotation(self, x_full: np.ndarray) -> np.ndarray:
        """(3, 3) R(w) T0: the probe frame's orientation in DH frame J (full-pose rows only)."""
        *_, w = self._split_pose(np.asarray(x_full, float).reshape(-1))
        return self.full_pose.tool_rotation if w is None else fp.rotation(w) @ self.full_pose.tool_rotation

    def rotation_errors(self, x_full: np.ndarray) -> np.ndarray:
        """(N,) angle of R_pred M^T per row, rad (full-pose rows only)."""
        return np.linalg.norm(fp.rotation_errors(self.full_pose, self.predicted_rotations(x_full)), axis=-1)

    def _full_pose_residuals(self, x: np.ndarray) -> np.ndarray:
        terms = self.full_pose
        pos = (self.predict(x) - self.measured) * terms.position_weight
        rot = fp.whitened_rotation(terms, fp.rotation_errors(terms, self.predicted_rotations(x)))
        return np.concatenate([pos.reshape(-1), rot.reshape(-1)])

    def _position_jacobian(self, x: np.ndarray, q) -> np.ndarray:
        """(N, 3, P) d position (mm) / d parameters; the probe turn's columns are zero."""
        n_extra = self.full_pose.n_extra
        head = x[: x.size - n_extra]
        jac = self.model.jacobian(head, q) if not self.frames.n_extra else self.frames.jacobian(self.model, head, q)
        return np.concatenate([jac, np.zeros(jac.shape[:2] + (n_extra,))], axis=2)

    def _full_pose_jacobian(self, x: np.ndarray) -> np.ndarray:
        """(6N, P) d whitened residuals / d parameters, JACOBIAN_CHUNK rows at a time."""
        terms = self.full_pose
        model_x, base, tool, w = self._split_pose(x)
        base_rot = self._base_rotation(base)
        n, p = self.n_poses, self.n_params
        pos_rows, rot_rows = np.empty((n, 3, p)), np.empty((n, 3, p))
        for start in range(0, n, JACOBIAN_CHUNK):
            part = slice(start, start + JACOBIAN_CHUNK)
            chunk = self._chunk(part)
            pos_rows[part] = self._position_jacobian(x, chunk) * terms.position_weight[part, :, None]
            flange = self.model.frames(model_x, chunk)[:, -1, :3, :3]
            omega = np.zeros((len(flange), 3, p))
            omega[:, :, : self.n_model] = base_rot @ fp.model_angular_jacobian(self.model, model_x, chunk, tool, flange)
            k = self.n_model
            if base is not None:  # the base turn; its shift and the tool point do not turn the probe
                omega[:, :, k + 3 : k + 6] = self.frames.prior_rotation @ fp.rotation_rates(base[3:])
            if w is not None:
                omega[:, :, p - 3 :] = base_rot @ flange @ fp.rotation_rates(w)
            predicted = base_rot @ flange @ self.probe_rotation(x)
            phi = fp.log_rotation(predicted @ np.swapaxes(terms.measured[part], 1, 2))
            rot_rows[part] = terms.rotation_weight[part] @ fp.inverse_left_jacobian(phi) @ omega
        return np.concatenate([pos_rows.reshape(-1, p), rot_rows.reshape(-1, p)])


def _full_pose_terms(model, frames: FrameModel, dataset: Dataset, poses, estimate_tool: bool, tool_rotation=None):
    """The full-pose terms of a dataset with orientation columns (None without); the prior T0 from these data unless given."""
    pose = getattr(dataset, "pose", None)
    if pose is None:
        return None
    if pose.n != dataset.n:
        raise InputError(f"the dataset has {dataset.n} rows but {pose.n} orientations")
    if dataset.targets_mm is not None or frames.plate:
        raise InputError("orientation columns describe one probe frame per pose; several targets per pose take positions only")
    flange = model.frames(np.zeros(model.n_params), poses)[:, -1, :3, :3]
    return fp.terms_for(pose, flange, frames.prior_rotation, estimate_tool, tool_rotation)
