"""``calsim plan`` as calls: build the candidate pool, keep what the tracker sees, plan, and verify in a world.

    from calsim.models import load_robot
    from calsim.sim.visibility import LineOfSight
    from calsim.optim.studies.plan_campaign import plan_campaign
    out = plan_campaign(load_robot("kr10-paper"), "dh-hayati", LineOfSight((2500, 0, 800)), noise_mm=0.01, target_mm=0.02)
    out.poses_deg          # (n, 6) in measuring order; out.plan.curve: predicted mm after each pose

The planning itself (optim/planning.py) sees Jacobians only; this module adds the simulator's
parts: the random collision-free pool (sim/campaign.py), the tracker's view (sim/visibility.py)
and, for ``verify_plan``, a simulated campaign calibrated with LM and judged on noise-free
held-out poses, beside random sets of the same size drawn from the same visible candidates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from calsim.files.exceptions import InputError
from calsim.models.robot import Robot
from calsim.models.world import World
from calsim.optim.planning import Plan, plan_poses
from calsim.optim.pose_selection import pool_jacobian
from calsim.sim.campaign import candidate_pool, simulate
from calsim.sim.defaults import DEFAULT_MARGIN_DEG
from calsim.sim.noise import IsotropicNoise
from calsim.sim.tracker import TrackerPlacement
from calsim.sim.visibility import LineOfSight, ViewedPool, view_pool

DEFAULT_PLAN_POOL = 5000  # random candidates: about 5 % of them face a tracker 2.5 m away within 30 deg
WORKSPACE_POSES = 1000  # random collision-free poses the predicted held-out error is averaged over
VALIDATION_POSES = 200  # held-out poses of a verification (as ``calsim run``)
RANDOM_SETS = 5  # random sets of the plan's size a verification compares with
RANDOM_STREAM = 0x504C414E  # tags the random comparison sets' stream ("PLAN")


@dataclass(frozen=True, eq=False)
class PlannedCampaign:
    """A plan with the pool it came from."""

    plan: Plan
    pool: ViewedPool  # every candidate and why the tracker could not see it
    source: dict  # where the candidates came from: {"random": n, "seed": s, "margin_deg": m} or {"file": path}
    model: str
    sight: LineOfSight

    @property
    def candidates_deg(self) -> np.ndarray:
        """(M, J) the visible candidates, degrees (mm for a slide)."""
        return self.pool.q_deg[self.pool.visible]

    @property
    def pool_rows(self) -> list[int]:
        """Indices into the pool of the planned poses, in measuring order."""
        return [int(i) for i in np.flatnonzero(self.pool.visible)[list(self.plan.order)]]

    @property
    def poses_deg(self) -> np.ndarray:
        """(n, J) the planned poses in measuring order."""
        return self.candidates_deg[list(self.plan.order)]

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "line_of_sight": self.sight.describe(),
            "pool": {**self.source, "n": int(len(self.pool.q_deg)), "visible": int(self.pool.visible.sum()), "rejected": self.pool.rejected()},
            "workspace_poses": WORKSPACE_POSES,
            **self.plan.to_dict(),
        }


def plan_campaign(
    arm: Robot,
    model: str,
    sight: LineOfSight,
    *,
    noise_mm: float,
    target_mm: float,
    pool_deg: np.ndarray | None = None,
    pool_n: int = DEFAULT_PLAN_POOL,
    seed: int = 0,
    margin_deg: float = DEFAULT_MARGIN_DEG,
    source: dict | None = None,
    figure: str = "mean",
) -> PlannedCampaign:
    """Plan the fewest visible poses that reach ``target_mm`` (see optim/planning.py).

    pool_deg: (M, J) candidates (a pool file), else ``pool_n`` random collision-free ones from
    ``seed``'s pose stream. The workspace the error is judged on is always the first
    WORKSPACE_POSES random collision-free poses of that stream. InputError (one line) for a
    tracker inside the arm, an empty pool, a pool of another robot, an unreachable target.
    """
    if pool_deg is None:
        pool_deg = candidate_pool(arm, pool_n, seed, margin_deg)
        source = {"random": int(pool_n), "seed": int(seed), "margin_deg": float(margin_deg)}
    pool_deg = np.atleast_2d(np.asarray(pool_deg, float))
    if pool_deg.size == 0:
        raise InputError("the candidate pool is empty")
    if pool_deg.shape[1] != arm.n_joints:
        raise InputError(f"the pool has {pool_deg.shape[1]} joint columns, {arm.name} has {arm.n_joints} joints")
    q = arm.q_from_file(pool_deg)
    outside = np.any((q < arm.limits[:, 0]) | (q > arm.limits[:, 1]), axis=1)
    if outside.any():
        raise InputError(f"{int(outside.sum())} of the {len(pool_deg)} pool poses lie outside the joint limits of {arm.name} "
                         f"(first: row {int(np.argmax(outside)) + 1}); is the pool for another robot?")
    viewed = view_pool(arm, sight, pool_deg)
    candidates = viewed.q_deg[viewed.visible]
    if len(candidates) == 0:
        rejected = ", ".join(f"{k} {v}" for k, v in viewed.rejected().items() if v)
        raise InputError(f"the tracker sees none of the {len(pool_deg)} candidates ({rejected}); move the tracker or widen --smr-angle-deg")
    workspace = pool_deg[:WORKSPACE_POSES] if source and "random" in source else candidate_pool(arm, WORKSPACE_POSES, seed, margin_deg)
    jac, names, mask = pool_jacobian(arm, candidates, (), model)
    work, _, _ = pool_jacobian(arm, workspace, (), model)
    plan = plan_poses(jac, work, names, mask, noise_mm=noise_mm, target_mm=target_mm, figure=figure)
    return PlannedCampaign(plan, viewed, dict(source or {}), model, sight)


def facing_placement(tracker_mm) -> TrackerPlacement:
    """The tracker at ``tracker_mm`` with its x axis turned towards the robot's base axis (yaw only)."""
    x, y, _ = (float(v) for v in tracker_mm)
    return TrackerPlacement((x, y, float(tracker_mm[2])), (0.0, 0.0, math.degrees(math.atan2(-y, -x))))


@dataclass(frozen=True)
class Verification:
    """The plan measured in a world and calibrated (LM), beside random sets of the same size; mm against the truth."""

    planned_mm: float  # held-out mean error of the planned poses, noise-free held-out poses
    predicted_mm: float | None  # what the plan predicted
    random_mm: tuple[float, ...]  # the same for each random set of the plan's size from the visible candidates
    n_poses: int
    seed: int

    @property
    def random_median_mm(self) -> float | None:
        return float(np.median(self.random_mm)) if self.random_mm else None

    def to_dict(self) -> dict:
        return {"method": "lm", "seed": self.seed, "n_poses": self.n_poses, "planned_mm": self.planned_mm, "predicted_mm": self.predicted_mm,
                "random_mm": list(self.random_mm), "random_median_mm": self.random_median_mm, "validation_poses": VALIDATION_POSES}


def held_out_truth_mm(world: World, model: str, q_deg: np.ndarray, held_out, *, noise_mm: float, seed: int, placement: TrackerPlacement, **world_options) -> float:
    """Calibrate (LM) on ``q_deg`` measured in ``world`` and return the held-out mean error against the true positions, mm."""
    from calsim.optim.calibration import calibrate

    data = simulate(world, None, noise=IsotropicNoise(noise_mm), seed=seed, placement=placement, q_deg=q_deg, **world_options)
    result = calibrate(world.robot, data, method="lm", seed=seed, validation=held_out, model=model)
    truth = result.record.validation.truth
    if truth is None:
        raise InputError("the held-out set has no true positions to judge the plan on")
    return float(truth.mean_mm)


def verify_plan(
    world: World,
    campaign: PlannedCampaign,
    *,
    noise_mm: float,
    seed: int = 0,
    random_sets: int = RANDOM_SETS,
    **world_options,
) -> Verification:
    """Measure the plan in ``world`` (``world_options``: ``simulate``'s effects / outliers), calibrate with LM, judge on noise-free held-out poses.

    The held-out set is VALIDATION_POSES random poses from seed + 1 (as ``calsim run``); the
    random sets draw the plan's number of poses from the visible candidates, from a stream of their own.
    """
    placement = facing_placement(campaign.sight.tracker_mm)
    held_out = simulate(world, None, VALIDATION_POSES, noise=IsotropicNoise(noise_mm), seed=seed + 1, placement=placement,
                        **{k: v for k, v in world_options.items() if k == "effects"})
    options = dict(noise_mm=noise_mm, seed=seed, placement=placement, **world_options)
    planned = held_out_truth_mm(world, campaign.model, campaign.poses_deg, held_out, **options)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(RANDOM_STREAM,)))
    cands, n = campaign.candidates_deg, campaign.plan.n
    randoms = tuple(held_out_truth_mm(world, campaign.model, cands[np.sort(rng.choice(len(cands), n, replace=False))], held_out, **options)
                    for _ in range(random_sets))
    return Verification(planned, campaign.plan.predicted_mm, randoms, n, seed)


AUTO_RADIUS_MM = 2500.0  # --tracker auto: candidate placements on a circle about axis 1 ...
AUTO_HEIGHT_MM = 800.0  # ... at the height of a tracker on its stand
AUTO_COUNT = 8  # ... every 45 deg


def auto_placements(radius_mm: float = AUTO_RADIUS_MM, height_mm: float = AUTO_HEIGHT_MM, count: int = AUTO_COUNT) -> list[tuple[float, float, float]]:
    """``count`` tracker positions (mm) evenly around the robot's base axis, first on +x."""
    turns = 2 * math.pi * np.arange(count) / count
    return [(round(radius_mm * math.cos(t), 6) + 0.0, round(radius_mm * math.sin(t), 6) + 0.0, float(height_mm)) for t in turns]  # + 0.0: no -0


def plan_best_placement(arm: Robot, model: str, sight: LineOfSight, placements, **options) -> tuple[PlannedCampaign, list[dict]]:
    """Plan from each tracker position of ``placements`` (``sight`` gives the reflector) and keep the one needing the fewest poses.

    Ties go to the lower predicted error, then to the earlier placement. ``options``: those of
    ``plan_campaign``; a random pool is drawn once and shared. Returns the best campaign and one
    row per placement (position, poses or None, predicted mm or the best reachable figure, visible
    candidates). InputError if no placement reaches the target.
    """
    from dataclasses import replace

    from calsim.optim.planning import Unreachable

    if options.get("pool_deg") is None:
        n, seed, margin = options.pop("pool_n", DEFAULT_PLAN_POOL), options.get("seed", 0), options.pop("margin_deg", DEFAULT_MARGIN_DEG)
        options["pool_deg"] = candidate_pool(arm, n, seed, margin)
        options["source"] = {"random": int(n), "seed": int(seed), "margin_deg": float(margin)}
    best, rows, best_figure = None, [], None
    for position in placements:
        try:
            campaign = plan_campaign(arm, model, replace(sight, tracker_mm=tuple(position)), **options)
        except Unreachable as exc:
            rows.append({"tracker_mm": list(position), "n_poses": None, "best_reachable_mm": exc.best_mm})
            best_figure = exc.best_mm if best_figure is None or (exc.best_mm is not None and exc.best_mm < best_figure) else best_figure
            continue
        except InputError as exc:  # e.g. the tracker sees none of the pool from there
            rows.append({"tracker_mm": list(position), "n_poses": None, "reason": str(exc)})
            continue
        p = campaign.plan
        rows.append({"tracker_mm": list(position), "n_poses": p.n, "predicted_mm": p.predicted_mm, "visible": int(campaign.pool.visible.sum())})
        if best is None or (p.n, p.predicted_mm) < (best.plan.n, best.plan.predicted_mm):
            best = campaign
    if best is None:
        figure = "no figure" if best_figure is None else f"at best {best_figure:.4g} mm"
        raise InputError(f"target {options['target_mm']:g} mm cannot be reached from any of the {len(rows)} tracker placements tried ({figure})")
    return best, rows
