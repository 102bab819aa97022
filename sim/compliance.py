"""Joint compliance under gravity and payload: the static equilibrium an elastic arm sags into.

Each joint's transmission is a torsion spring of stiffness k_i (N m/rad) between the motor side,
held by the servo at the commanded (encoder) angle q_cmd, and the link side q. The arm comes to
rest where the springs carry gravity:

    k_i (q_i - q_cmd_i) + g_i(q) = 0      g(q): joint torques that hold the arm against gravity

MuJoCo gives the left-hand side directly: with joint springs (stiffness k, springref = q_cmd) and
zero velocity and acceleration, ``mj_inverse``'s ``qfrc_inverse`` is the actuator torque still
needed, g(q) + k (q - q_cmd); the equilibrium is its root (docs/design.md). The root is found by a
chord Newton iteration whose Jacobian, k + dg/dq, is taken once per pose by finite differences.

Masses: each link body gets a mass at the middle of its segment o_{i-1} -> o_i (the geometry of
``models/mjcf.py``; its placeholder masses are replaced), plus a point-like payload on the flange.
The kinematics are untouched: the sagged arm is measured with the same MuJoCo model as the rigid
one, only at the sagged joint angles. Units: kg, N m/rad, mm in the interfaces, metres in MuJoCo.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.mjcf import MM, build_spec, link_name
from calsim.models.robot import Robot
from calsim.models.world import World, as_world

PAYLOAD_BODY = "payload"
NEWTON_STEP_TOL_RAD = 1e-14  # stop when the last Newton step is this small (~1e-11 mm at the flange)
NEWTON_MAX_ITER = 50
FD_STEP_RAD = 1e-6  # finite-difference step for dg/dq; g is smooth, k dominates the Jacobian


@dataclass(frozen=True)
class Compliance:
    """Joint stiffness, link masses and payload of a gravity-loaded arm (one entry per joint)."""

    name: str  # label used in study files and results ("kr10", or a user's own)
    stiffness_nm_per_rad: tuple[float, ...]  # k_i, transmission torsional stiffness of joint i
    link_mass_kg: tuple[float, ...]  # mass of link i (the body moved by joint i), at its segment's middle
    payload_kg: float = 0.0  # mass on the flange
    payload_com_mm: tuple[float, float, float] = (0.0, 0.0, 100.0)  # its centre of mass, flange frame

    def __post_init__(self):
        k, m = self.stiffness_nm_per_rad, self.link_mass_kg
        if len(k) != len(m):
            raise InputError(f"compliance {self.name!r}: {len(k)} stiffness values but {len(m)} link masses")
        if not all(math.isfinite(v) and v > 0 for v in k):
            raise InputError(f"compliance {self.name!r}: joint stiffness must be finite and > 0 N m/rad")
        if not all(math.isfinite(v) and v >= 0 for v in m):
            raise InputError(f"compliance {self.name!r}: link masses must be finite and >= 0 kg")
        if not (math.isfinite(self.payload_kg) and self.payload_kg >= 0):
            raise InputError(f"payload must be a finite mass >= 0 kg, got {self.payload_kg}")
        if len(self.payload_com_mm) != 3 or not all(math.isfinite(v) for v in self.payload_com_mm):
            raise InputError(f"compliance {self.name!r}: payload_com_mm must be three finite numbers")

    @property
    def n_joints(self) -> int:
        return len(self.stiffness_nm_per_rad)

    def with_payload(self, payload_kg: float) -> Compliance:
        return Compliance(self.name, self.stiffness_nm_per_rad, self.link_mass_kg, float(payload_kg), self.payload_com_mm)

    def describe(self) -> dict:
        return {
            "name": self.name,
            "stiffness_nm_per_rad": list(self.stiffness_nm_per_rad),
            "link_mass_kg": list(self.link_mass_kg),
            "payload_kg": self.payload_kg,
            "payload_com_mm": list(self.payload_com_mm),
        }


# A 10 kg-payload, ~160 kg arm of the KR10 R1420 class. Stiffness: the 1e5..1e6 N m/rad range of
# published joint-stiffness identifications for arms of this size on A1-A3, a decade lower on the
# wrist. Masses: carousel, lower arm, elbow housing with the wrist motors, forearm, wrist, flange.
# Plausible class values, not identified on a real KR10.
KR10 = Compliance(
    name="kr10",
    stiffness_nm_per_rad=(1.0e6, 6.0e5, 4.0e5, 6.0e4, 6.0e4, 3.0e4),
    link_mass_kg=(40.0, 30.0, 25.0, 12.0, 4.0, 1.0),
    payload_kg=10.0,
)
PRESETS = {"kr10": KR10}


def _segment_middle(body) -> np.ndarray:
    """Middle of o_{i-1} -> o_i in body i's own frame, metres (o_{i-1} is at -R^T p)."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, np.asarray(body.quat, float))
    return 0.5 * (-rot.reshape(3, 3).T @ np.asarray(body.pos, float))


class SagSolver:
    """Static equilibrium of the actual arm (a World) under gravity, with springs."""

    def __init__(self, actual: Robot | World, error_table: np.ndarray | None = None, compliance: Compliance | None = None):
        """actual: the World (then ``SagSolver(world, compliance=c)``), or a nominal Robot with an
        error table (J, 4) for the DH-only world."""
        world = as_world(actual, error_table)
        robot = world.robot
        if compliance is None:
            raise ValueError("SagSolver needs a Compliance")
        if robot.has_prismatic:
            raise InputError(f"simulated joint compliance (sag) models revolute joints only; robot {robot.name} has a prismatic joint")
        if compliance.n_joints != robot.n_joints:
            raise InputError(
                f"compliance {compliance.name!r} describes {compliance.n_joints} joints, robot {robot.name} has {robot.n_joints}"
            )
        self.robot = robot
        self.compliance = compliance
        spec = build_spec(world)
        for i, mass in enumerate(compliance.link_mass_kg):
            body = spec.body(link_name(i + 1))
            body.mass = mass
            body.ipos = _segment_middle(body)
        if compliance.payload_kg > 0:
            payload = spec.body(link_name(robot.n_joints)).add_body(name=PAYLOAD_BODY, pos=[0.0, 0.0, 0.0])
            payload.explicitinertial = True
            payload.mass = compliance.payload_kg
            payload.ipos = np.array(compliance.payload_com_mm) * MM
            payload.inertia = [1e-6, 1e-6, 1e-6]  # statics only: rotational inertia plays no part
        self.model = spec.compile()
        self.model.jnt_stiffness[: robot.n_joints] = compliance.stiffness_nm_per_rad
        # Contacts and joint limits would add constraint forces to qfrc_inverse; poses are
        # collision-free and inside the limits, and the sag is a fraction of a milliradian.
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.data = mujoco.MjData(self.model)
        self.stiffness = np.array(compliance.stiffness_nm_per_rad, float)

    def _residual(self, q: np.ndarray, q_cmd: np.ndarray) -> np.ndarray:
        """(J,) g(q) + k (q - q_cmd), N m: the torque still needed to hold the link side at q."""
        n = self.robot.n_joints
        self.model.qpos_spring[:n] = q_cmd
        self.data.qpos[:n] = q
        self.data.qvel[:] = 0.0
        self.data.qacc[:] = 0.0
        mujoco.mj_inverse(self.model, self.data)
        return self.data.qfrc_inverse[:n].copy()

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """(N, J) joint torques holding the arm still against gravity at q (N, J) rad, N m."""
        q = np.atleast_2d(np.asarray(q, float))
        return np.array([self._residual(row, row) for row in q])  # spring slack: only gravity left

    def equilibrium(self, q_cmd: np.ndarray) -> np.ndarray:
        """(N, J) link-side joint angles, rad, where the arm rests for commanded angles q_cmd (N, J) rad."""
        q_cmd = np.atleast_2d(np.asarray(q_cmd, float))
        return np.array([self._solve_one(row) for row in q_cmd])

    def _solve_one(self, q_cmd: np.ndarray) -> np.ndarray:
        n = self.robot.n_joints
        r0 = self._residual(q_cmd, q_cmd)
        jac = np.empty((n, n))
        for j in range(n):
            step = q_cmd.copy()
            step[j] += FD_STEP_RAD
            jac[:, j] = (self._residual(step, q_cmd) - r0) / FD_STEP_RAD
        q, r = q_cmd.copy(), r0
        for _ in range(NEWTON_MAX_ITER):
            dq = np.linalg.solve(jac, r)
            q = q - dq
            if np.max(np.abs(dq)) < NEWTON_STEP_TOL_RAD:
                return q
            r = self._residual(q, q_cmd)
        raise InputError(
            f"compliance {self.compliance.name!r}: no static equilibrium near the commanded pose "
            "(joints too soft for the load?)"
        )
