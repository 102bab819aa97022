"""Registration of a calibrated arm on a new session: the arm held as identified, only the base and / or tool estimated.

When the tracker is moved or the probe remounted, a calibration's arm (any identification model:
its DH errors, frame placements, compliance or lumped gravity terms, as ``models.calibrated.
CalibratedArm`` holds them) still describes the robot; what changed is where the robot stands in
the tracker's frame (the base block) and where the measured point sits on the flange (the tool
block). ``register`` estimates just those from a few poses of the new session, with the same
machinery as ``calsim calibrate --estimate`` (optim/frames.py: the correction's convention, the
data-derived prior when the tracker stands metres away or turned, LM), and returns the arm with
the new frames. A held-out set of the new session then measures the calibration's accuracy there
(docs/workflow.md, "re-registering a calibration").

How the arm is held: ``ArmModel`` is an identification model with no parameters whose forward
kinematics are the calibrated arm's own (``CalibratedArm.frames``; everything the arm knows,
including modifiers added later, comes through that one call). The frame blocks follow it exactly
as they follow any model, so the problem, the identifiability report, the uncertainty, the misfit
test and the result record are the calibration path's (optim/calibration.py).

With the base estimated, the arm is first taken back to the robot base frame: the calibration's
own registration R (``CalibratedArm.registration``, B E(b) = R B E(b_m) in models/calibrated.py)
is removed and the new one, R', put in its place: B E(b') = R' B E(b_m). Without the base, the
calibration's placement is kept and the points stay in the old tracker frame. The tool block
corrects the calibrated tool (DH frame J, mm).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models import kinematics
from calsim.models.calibrated import CalibratedArm
from calsim.models.dataset import Dataset
from calsim.models.transforms import placement, rotation_angles

from .calibration import Calibration, calibrate, prepare
from .idmodels.base import ModelBase, joint_angles, single

DEFAULT_ESTIMATE = ("base", "tool")
METHOD = "lm"  # a local least-squares fit from the prior: the frames are 6 + 3 well-posed parameters


class ArmModel(ModelBase):
    """A calibrated arm as an identification model with no parameters (x has shape (0,) or (K, 0)).

    ``positions`` (K, N, 3) mm, ``frames`` (N, J+1, 4, 4): the arm's own, at joint angles q (N, J)
    rad (mm for a prismatic joint), in the frame the arm is placed in (module docstring). The last
    flange frames are kept, so a fit's repeated evaluations on the same poses cost one pass.
    """

    def __init__(self, arm: CalibratedArm):
        self.arm = arm
        self._last: tuple[bytes, np.ndarray] | None = None  # (q's bytes, its frames): LM asks the same poses again and again

    @property
    def name(self) -> str:
        return self.arm.model  # the record names the model whose arm it carries

    @property
    def summary(self) -> str:
        return f"the calibrated {self.arm.model} arm of {self.arm.nominal.name}, held as identified (registration only)"

    @property
    def robot(self):
        return self.arm.nominal

    @property
    def names(self) -> tuple[str, ...]:
        return ()

    @property
    def units(self) -> tuple[str, ...]:
        return ()

    @property
    def length_mask(self) -> np.ndarray:
        return np.zeros(0, bool)

    def frames(self, x, q) -> np.ndarray:
        q = joint_angles(q)
        if q.ndim != 2:
            raise ValueError("ArmModel takes one set of joint angles (N, J) for every parameter vector")
        key = q.tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self.arm.frames(q))
        return self._last[1]

    def positions(self, x, q, tool=None) -> np.ndarray:
        x = np.asarray(x, float)
        one, k = x.ndim <= 1, 1 if x.ndim <= 1 else len(x)
        flange = self.frames(x, q)[:, -1]
        tool = self.robot.tool if tool is None else np.asarray(tool, float)
        tools = np.broadcast_to(tool, (k, 3))
        out = np.einsum("nij,kj->kni", flange[:, :3, :3], tools) + flange[None, :, :3, 3]
        return single(out, one)

    def joint_axes(self, x, q):
        return kinematics.joint_axes(self.robot, self.frames(x, q))

    def jacobian(self, x, q, tool=None) -> np.ndarray:
        return np.zeros((len(joint_angles(q)), 3, 0))

    def default_bounds(self, length_mm=None, angle_rad=None):
        return np.zeros(0), np.zeros(0)

    def error_table(self, x):
        return np.array(self.arm.dh_errors) if self.arm.model.split("+")[0] in ("dh", "offsets") else None

    def world_terms(self, x) -> dict:
        return {"dh_errors": np.array(self.arm.dh_errors), "base": np.array(self.arm.base), "placements": np.array(self.arm.placements)}


def _outer(arm: CalibratedArm) -> np.ndarray:
    """(4, 4) the arm's registration R: the robot base frame in the measurement frame."""
    return placement(arm.registration)


def in_robot_base_frame(arm: CalibratedArm) -> CalibratedArm:
    """The arm with its registration removed: B E(b_m) = R^-1 B E(b), predictions in the robot base frame."""
    b = arm.nominal.base
    base = np.linalg.inv(b) @ np.linalg.inv(_outer(arm)) @ b @ placement(arm.base)
    return replace(arm, base=_six(base), registration=np.zeros(6), gravity=np.array([0.0, 0.0, -1.0]))


def _six(matrix: np.ndarray) -> np.ndarray:
    return np.concatenate([matrix[:3, 3], rotation_angles(matrix[:3, :3])])


def registered_arm(held: CalibratedArm, estimate: tuple[str, ...], problem, x) -> CalibratedArm:
    """The arm ``held`` (the model of ``problem``) with the frames ``problem``'s blocks put at x (P,).

    Base estimated: R' replaces the registration (B E(b') = R' B E(b_m)) and gravity turns with it;
    tool estimated: the corrected tool (DH frame J, mm). Every other term is ``held``'s."""
    rot, trans, tool = problem.frames.placement(problem.model, np.asarray(x, float))
    arm = held
    if "base" in estimate:
        outer = np.eye(4)
        outer[:3, :3], outer[:3, 3] = rot, trans
        b = held.nominal.base
        base = np.linalg.inv(b) @ outer @ b @ placement(held.base)
        arm = replace(arm, base=_six(base), registration=_six(outer), gravity=rot @ np.array([0.0, 0.0, -1.0]))
    if "tool" in estimate:
        arm = replace(arm, nominal=held.nominal.with_tool(tool))
    return arm


@dataclass(frozen=True, eq=False)
class Registration:
    """A registration's outcome: the fit (a ``Calibration`` of the frame blocks) and the arm with its new frames."""

    calibration: Calibration  # problem, result, record (the frames' parameters, validation, misfit)
    arm: CalibratedArm  # the calibration's arm, the estimated frames replaced
    estimate: tuple[str, ...]


def parse_register_estimate(text: str | None) -> tuple[str, ...]:
    """--estimate of ``calsim register``: base, tool or both (the default); a registration estimates at least one."""
    from .frames import parse_estimate

    if text is None:
        return DEFAULT_ESTIMATE
    blocks = parse_estimate(text)
    if not blocks:
        raise InputError(f"--estimate must name base, tool or base,tool for a registration, got {text!r}")
    return blocks


def register(
    arm: CalibratedArm, dataset: Dataset, *, estimate: tuple[str, ...] = DEFAULT_ESTIMATE, validation: Dataset | None = None,
    seed: int = 0, noise_mm: float | None = None, extra: dict | None = None, callback=None,
) -> Registration:
    """Estimate ``estimate`` (a subset of base, tool) of ``arm`` from ``dataset``, the arm held as identified.

    dataset: poses of the new session (joint angles as read, points in its tracker frame, mm);
    validation: held-out poses of the same session, scored after the registration. Too few poses
    for the blocks asked, several targets per pose, orientation rows: InputError. Same inputs, same
    result bit for bit (LM from a data-derived start; ``seed`` is recorded only).
    """
    estimate = tuple(b for b in DEFAULT_ESTIMATE if b in estimate)
    if not estimate:
        raise InputError("a registration estimates the base, the tool or both")
    for data in (dataset, validation):
        if data is None:
            continue
        if data.targets_mm is not None:
            raise InputError("a registration takes one target per pose; this file measures several (a target plate)")
        if data.pose is not None:
            raise InputError("a registration fits positions; drop --orientation-columns for now")
    held = in_robot_base_frame(arm) if "base" in estimate else arm
    model = ArmModel(held)
    prepared = prepare(held.nominal, dataset, estimate=estimate, model=model)
    cal = calibrate(held.nominal, dataset, method=METHOD, seed=seed, validation=validation, estimate=estimate, model=model,
                    prepared=prepared, noise_mm=noise_mm, extra=extra, callback=callback)
    return Registration(cal, registered_arm(held, estimate, cal.problem, cal.x), estimate)


__all__ = ["ArmModel", "DEFAULT_ESTIMATE", "Registration", "in_robot_base_frame", "parse_register_estimate", "register", "registered_arm"]
