"""ISO 9283-style pose accuracy and repeatability of the arm in the simulated world.

The test cube (ISO 9283 sec. 6.2): a cube of side CUBE_SIDE_MM centred at CUBE_CENTRE_MM in the
robot base frame (inside the KR10's working volume); P1 its centre, P2..P5 on the diagonal plane
through two opposite edges, at 10 % of the diagonal from the corners. The flange points straight
down (flange z = -z of the base) at every point. n cycles (ISO: 30) visit P1..P5 in order; each
approach starts from the point's command minus APPROACH_DEG on every joint, so every joint arrives
moving in the positive direction (ISO: the same direction every time) and backlash always takes
up the same side. The servo settles anywhere within one encoder count of the command (uniform in
+-step/2: what makes the cycles differ), backlash and gravity sag as in sim/joint_effects.py, the
attained point measured by the virtual tracker's noise model.

Per point (ISO 9283 sec. 7.2.1 / 7.2.2): AP = |x̄ - x_c| (barycentre of the attained positions
minus the commanded position), RP = l̄ + 3 S_l with l_j = |x_j - x̄| and S_l the sample standard
deviation. Three command sets: ``nominal`` (nominal-model inverse kinematics: before
calibration), ``geometric`` (the calibrated geometry only: a +compliance calibration without its
sag term; equal to ``compensated`` for a rigid model), ``compensated`` (the whole calibrated model,
optim/compensation.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calsim.models.calibrated import CalibratedArm
from calsim.models.world import World
from calsim.optim.compensation import compensate_targets, nominal_arm, solve
from calsim.sim.compliance import SagSolver
from calsim.sim.joint_effects import JointEffects, apply_backlash

CUBE_CENTRE_MM = (1000.0, 0.0, 700.0)  # in front of the KR10, mid height of its working volume
CUBE_SIDE_MM = 400.0
CYCLES = 30
APPROACH_DEG = 1.0
DOWN = np.diag([1.0, -1.0, -1.0])  # flange z pointing down


def iso_cube_points(centre_mm=CUBE_CENTRE_MM, side_mm: float = CUBE_SIDE_MM) -> np.ndarray:
    """(5, 3) P1..P5, mm: centre, then four points on the diagonal plane at 10 % of its diagonal from its corners."""
    c = np.asarray(centre_mm, float)
    h = 0.5 * side_mm
    corners = np.array([[-h, -h, -h], [h, h, -h], [h, h, h], [-h, -h, h]])  # the plane through two opposite edges
    return np.vstack([c, c + 0.8 * corners])  # 10 % of the corner-to-corner distance in from each corner: 0.8 of the half-diagonal


def iso_figures(attained: np.ndarray, commanded: np.ndarray) -> dict:
    """AP and RP per point from attained (n, 3) positions and the commanded position (3,), mm."""
    bary = attained.mean(axis=0)
    dist = np.linalg.norm(attained - bary, axis=1)
    return {"AP_mm": float(np.linalg.norm(bary - commanded)), "RP_mm": float(dist.mean() + 3.0 * dist.std(ddof=1)),
            "barycentre_mm": bary.tolist()}


@dataclass(frozen=True)
class WorldArm:
    """The simulated arm the test is run on: geometry, joint effects, tracker noise."""

    world: World
    effects: JointEffects
    noise_sigma_mm: float = 0.01


def attained(arm: WorldArm, commands_rad: np.ndarray, rng: np.random.Generator, cycles: int) -> np.ndarray:
    """(cycles, P, 3) measured positions, mm, where the arm comes to rest for each command (P, J), approached from below."""
    eff = arm.effects
    step = np.radians(eff.encoder_step_deg)
    sag = SagSolver(arm.world, compliance=eff.compliance) if eff.compliance is not None else None
    out = np.empty((cycles,) + commands_rad.shape[:1] + (3,))
    for k in range(cycles):
        motor = commands_rad + rng.uniform(-0.5, 0.5, commands_rad.shape) * step
        path = np.empty((2 * len(motor), motor.shape[1]))  # approach pose, then the point
        path[0::2], path[1::2] = motor - np.radians(APPROACH_DEG), motor
        link = np.radians(apply_backlash(np.degrees(path), eff.backlash_deg))[1::2]
        if sag is not None:
            link = sag.equilibrium(link)
        out[k] = arm.world.target_positions(link) + rng.normal(0.0, arm.noise_sigma_mm, (len(link), 3))
    return out


def accuracy_test(calibrated: CalibratedArm, arm: WorldArm, points_mm=None, *, cycles: int = CYCLES, seed: int = 0) -> dict:
    """ISO 9283 AP / RP at ``points_mm`` (default the cube's P1..P5) for the three command sets (module docstring)."""
    points = iso_cube_points() if points_mm is None else np.atleast_2d(np.asarray(points_mm, float))
    nominal = nominal_arm(calibrated)
    seed_q = np.broadcast_to(np.radians([0.0, -90.0, 90.0, 0.0, 0.0, 0.0])[: calibrated.n_joints], (len(points), calibrated.n_joints))
    first = solve(nominal, points, np.clip(seed_q, *calibrated.nominal.limits.T), np.broadcast_to(DOWN, (len(points), 3, 3)))
    sets = {"nominal": first}
    sets["geometric"], _ = compensate_targets(calibrated.rigid(), points, first.q_rad)
    sets["compensated"], _ = compensate_targets(calibrated, points, first.q_rad)
    out = {"points_mm": points.tolist(), "cycles": cycles, "approach_deg": APPROACH_DEG, "sets": {}}
    for name, commands in sets.items():
        reached = attained(arm, commands.q_rad, np.random.default_rng(seed), cycles)
        per_point = [iso_figures(reached[:, i], points[i]) for i in range(len(points))]
        out["sets"][name] = {
            "status": list(commands.status), "commands_deg": np.degrees(commands.q_rad).tolist(), "per_point": per_point,
            "AP_mean_mm": float(np.mean([p["AP_mm"] for p in per_point])), "AP_max_mm": float(np.max([p["AP_mm"] for p in per_point])),
            "RP_max_mm": float(np.max([p["RP_mm"] for p in per_point])), "attained_mm": reached.tolist(),
        }
    return out


def calibrated_world_test(
    robot, world: World, effects: JointEffects, *, model: str = "dh+compliance", poses: int = 50, held_out: int = 200,
    noise_mm: float = 0.01, seed: int = 0, points_mm=None, cycles: int = CYCLES,
) -> tuple[dict, object]:
    """Simulate a campaign in ``world``, calibrate (LM, ``model``), run ``accuracy_test``; (document, Calibration)."""
    from calsim.optim.calibration import calibrate
    from calsim.optim.exported import exported_arm
    from calsim.sim.campaign import simulate
    from calsim.sim.noise import IsotropicNoise

    noise = IsotropicNoise(noise_mm)
    data = simulate(world, n_poses=poses, noise=noise, seed=seed, effects=effects)
    validation = simulate(world, n_poses=held_out, noise=noise, seed=seed + 1, effects=effects)
    cal = calibrate(robot, data, method="lm", model=model, validation=validation)
    arm, _ = exported_arm(cal)
    doc = accuracy_test(arm, WorldArm(world, effects, noise_mm), points_mm, cycles=cycles, seed=seed + 2)
    predicted = cal.validation.predicted.mean_mm  # against the held-out measurements: the tracker's noise included
    free = cal.validation.predicted.truth.mean_mm  # against the true positions: what an AP (no tracker in it) compares with
    ap = doc["sets"]["compensated"]["AP_mean_mm"]
    doc.update(model=model, poses=poses, noise_mm=noise_mm, seed=seed, held_out_mean_mm=cal.validation.mean_mm,
               predicted_held_out_mm=predicted, compensated_AP_over_predicted=ap / predicted,
               held_out_truth_mean_mm=cal.validation.truth.mean_mm, predicted_held_out_truth_mm=free,
               compensated_AP_over_predicted_truth=ap / free)
    return doc, cal
