"""The laser tracker's view of the reflector, checked in the MuJoCo model calsim builds (models/mjcf.py).

A pose counts for a campaign only if the tracker can measure it:

- ``beam``: the segment from the tracker to the reflector crosses none of the arm's geoms
  (``mujoco.mj_ray``). The reflector's own body, the last link, is left out of the test: the
  reflector is mounted on it, and whether the flange turns its back on the tracker is the
  acceptance test below, not a ray question. Static geoms (the floor) are left out too: the
  tracker and the reflector both stand above it, so it cannot lie between them.
- ``facing``: the reflector's axis (the flange z axis, or a stated normal in the flange frame,
  ``Robot.flange``) points at the tracker within the reflector's acceptance half-angle (a
  corner-cube reflector returns the beam only inside a cone about its axis, 30 deg typically).
- ``tracker``: the arm comes nearer to the tracker's position than ``clearance_mm`` (it would hit
  the instrument's head).

Candidates are also collision-free and inside the joint margins (sim/poses.py), which the pool
they come from already ensures. Positions are mm in the robot base frame (the MJCF's world
frame, metres inside MuJoCo only).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.mjcf import MM, TARGET_SITE, build_spec, qpos
from calsim.models.robot import Robot
from calsim.models.world import World, as_world

CAUSES = ("tracker", "beam", "facing")  # why a candidate is rejected, in the order they are tested
DEFAULT_HALF_ANGLE_DEG = 30.0  # acceptance half-angle of a common 1.5 in corner-cube reflector
DEFAULT_CLEARANCE_MM = 150.0  # the tracker head's radius, about the half-size of its box in models/mjcf.py


@dataclass(frozen=True)
class LineOfSight:
    """Where the tracker stands and what the reflector accepts."""

    tracker_mm: tuple[float, float, float]  # tracker position, robot base frame, mm
    normal_flange: tuple[float, float, float] = (0.0, 0.0, 1.0)  # reflector axis in the flange frame (unit after normalising)
    half_angle_deg: float = DEFAULT_HALF_ANGLE_DEG  # acceptance half-angle about that axis
    clearance_mm: float = DEFAULT_CLEARANCE_MM  # the arm must stay this far from the tracker's position

    def __post_init__(self):
        if len(self.tracker_mm) != 3 or not np.all(np.isfinite(self.tracker_mm)):
            raise InputError(f"the tracker position must be three finite numbers (mm), got {self.tracker_mm!r}")
        n = np.asarray(self.normal_flange, float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
            raise InputError(f"the reflector normal must be a non-zero vector 'nx,ny,nz', got {self.normal_flange!r}")
        if not (0.0 < self.half_angle_deg <= 180.0):
            raise InputError(f"the reflector's acceptance half-angle must be in (0, 180] deg, got {self.half_angle_deg:g}")
        if not (self.clearance_mm >= 0.0):
            raise InputError(f"the tracker clearance must be at least 0 mm, got {self.clearance_mm:g}")

    def describe(self) -> dict:
        return {"tracker_mm": [float(v) for v in self.tracker_mm], "smr_normal_flange": [float(v) for v in self.normal_flange],
                "smr_half_angle_deg": float(self.half_angle_deg), "clearance_mm": float(self.clearance_mm)}


class TrackerView:
    """The arm's MuJoCo model (no tracker body: the beam starts inside it) and the tests of one line of sight."""

    def __init__(self, actual: Robot | World, sight: LineOfSight):
        world = as_world(actual)
        self.robot = world.robot
        self.sight = sight
        self.model = build_spec(world).compile()
        self.data = mujoco.MjData(self.model)
        self._site = self.model.site(TARGET_SITE).id
        self._reflector_body = int(self.model.site_bodyid[self._site])
        self._arm_geoms = np.flatnonzero(self.model.body_rootid[self.model.geom_bodyid] != 0)  # geoms of moving bodies
        self._tracker_m = np.asarray(sight.tracker_mm, float) * MM
        normal = np.asarray(sight.normal_flange, float)
        self._normal_dh = self.robot.flange[:3, :3] @ (normal / np.linalg.norm(normal))  # in DH frame J (the last body)
        self._cos_limit = float(np.cos(np.radians(sight.half_angle_deg)))

    def set_pose(self, q_row: np.ndarray) -> None:
        """Put the arm at q_row (J,) rad (mm for a slide); tracker_gap_mm, beam_blocked and facing_cosine then read this pose."""
        self.data.qpos[: self.robot.n_joints] = qpos(self.robot, q_row)
        mujoco.mj_kinematics(self.model, self.data)

    def tracker_gap_mm(self) -> float:
        """Smallest distance from the tracker's position to the surface of an arm geom at the current pose, mm (< 0: inside)."""
        gaps = [_point_to_geom_m(self.model, self.data, g, self._tracker_m) for g in self._arm_geoms]
        return float(min(gaps)) / MM if gaps else float("inf")

    def beam_blocked(self) -> bool:
        """True if a geom of the arm (other than the reflector's own link) lies on the beam at the current pose."""
        target = self.data.site_xpos[self._site]
        vec = target - self._tracker_m  # unnormalised: the hit distance comes back in units of the beam's length
        geomid = np.zeros(1, np.int32)
        x = mujoco.mj_ray(self.model, self.data, self._tracker_m, vec, None, 0, self._reflector_body, geomid)
        return bool(0.0 <= x < 1.0)

    def facing_cosine(self) -> float:
        """Cosine of the angle between the reflector's axis and the direction to the tracker at the current pose."""
        target = self.data.site_xpos[self._site]
        axis = self.data.xmat[self._reflector_body].reshape(3, 3) @ self._normal_dh
        to_tracker = self._tracker_m - target
        return float(axis @ to_tracker / max(np.linalg.norm(to_tracker), 1e-12))

    def causes(self, q: np.ndarray) -> np.ndarray:
        """(N,) rejection cause per pose, an index into CAUSES or -1 when the tracker sees the reflector; q (N, J) rad (mm for a slide)."""
        q = np.atleast_2d(np.asarray(q, float))
        out = np.full(len(q), -1, dtype=int)
        for k, q_row in enumerate(q):
            self.set_pose(q_row)
            if self.tracker_gap_mm() < self.sight.clearance_mm:
                out[k] = CAUSES.index("tracker")
            elif self.beam_blocked():
                out[k] = CAUSES.index("beam")
            elif self.facing_cosine() < self._cos_limit:
                out[k] = CAUSES.index("facing")
        return out

    def check_placement(self) -> None:
        """InputError if the tracker stands inside the arm (at its zero pose, clipped into the joint ranges) or below the floor."""
        if self.sight.tracker_mm[2] < 0.0:
            raise InputError(f"the tracker at {_text(self.sight.tracker_mm)} mm is below the floor (z < 0)")
        home = np.clip(np.zeros(self.robot.n_joints), self.robot.limits[:, 0], self.robot.limits[:, 1])
        self.set_pose(home)
        if self.tracker_gap_mm() < 0.0:
            raise InputError(f"the tracker at {_text(self.sight.tracker_mm)} mm is inside the arm; place it outside the robot (base frame, mm)")


def _text(v) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in v) + ")"


def _point_to_geom_m(model: mujoco.MjModel, data: mujoco.MjData, g: int, point: np.ndarray) -> float:
    """Distance from ``point`` (3,) m to the surface of geom g (capsule, sphere or cylinder as a capsule; others by bounding sphere), m."""
    centre = data.geom_xpos[g]
    kind = model.geom_type[g]
    size = model.geom_size[g]
    if kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
        axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
        t = np.clip((point - centre) @ axis, -size[1], size[1])
        return float(np.linalg.norm(point - (centre + t * axis)) - size[0])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(np.linalg.norm(point - centre) - size[0])
    return float(np.linalg.norm(point - centre) - model.geom_rbound[g])


@dataclass(frozen=True, eq=False)
class ViewedPool:
    """Candidate poses and what the tracker's view made of them."""

    q_deg: np.ndarray  # (M, J) every candidate, degrees (mm for a slide)
    cause: np.ndarray  # (M,) index into CAUSES, -1: visible

    @property
    def visible(self) -> np.ndarray:
        """(M,) bool: the tracker sees the reflector."""
        return self.cause < 0

    def rejected(self) -> dict[str, int]:
        """Rejected candidates by cause (every cause listed, zeros included)."""
        return {name: int(np.sum(self.cause == i)) for i, name in enumerate(CAUSES)}


def view_pool(actual: Robot | World, sight: LineOfSight, q_deg: np.ndarray) -> ViewedPool:
    """Test every candidate (M, J) degrees against the line of sight; InputError for a tracker inside the arm."""
    view = TrackerView(actual, sight)
    view.check_placement()
    robot = view.robot
    q_deg = np.atleast_2d(np.asarray(q_deg, float))
    return ViewedPool(q_deg, view.causes(robot.q_from_file(q_deg)))
