"""The Rerun recording of ``calsim plan``: the curve, and the arm at each planned pose with the tracker's beam.

Entity paths (``pose`` timeline: the plan's measuring order, 0-based):

    plan/curve/predicted        the predicted held-out mean error after each pose, mm (from the first identifying prefix)
    plan/curve/target           the target, mm, drawn over the same poses
    plan/curve/verified         --verify: the held-out error of the plan measured in the world, at its last pose
    plan/curve/random_median    --verify: the median of the random sets of the same size, at the same pose
    world/robot/plan            the nominal arm at each planned pose (links and frame axes)
    plan/tracker                the tracker's position, mm (static)
    plan/beam                   the beam from the tracker to the reflector at each pose
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from calsim.models import kinematics

from .recording import log_arm, recording, send_series


def plan_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.TimeSeriesView(origin="plan/curve", name="predicted held-out mean error, mm (pose timeline)"),
            rrb.Spatial3DView(origin="/", contents=["+ /world/**", "+ /plan/tracker", "+ /plan/beam"], name="the arm at each planned pose, the beam"),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def write_plan_recording(path: Path, robot, campaign, verification: dict | None = None, pending: dict | None = None) -> None:
    """``robot``: the nominal arm; ``campaign``: a PlannedCampaign (optim/studies/plan_campaign.py); ``verification``: its ``Verification.to_dict()``, or None."""
    plan = campaign.plan
    with recording(path, kind="run", pending=pending) as rec:
        rec.send_blueprint(plan_blueprint(), make_active=False, make_default=True)
        start = next((k for k, v in enumerate(plan.curve) if v is not None), len(plan.curve))
        defined = np.array([v for v in plan.curve[start:]], float)
        poses = [rr.TimeColumn("pose", sequence=np.arange(start, len(plan.curve)))]
        rec.send_columns("plan/curve/predicted", indexes=poses, columns=rr.Scalars.columns(scalars=defined))
        rec.log("plan/curve/predicted", rr.SeriesLines(names="predicted", colors=[[20, 90, 200]]), static=True)
        send_series(rec, "plan/curve/target", "pose", np.full(len(plan.curve), plan.target_mm), "target", [200, 40, 40])
        if verification is not None:
            last = [rr.TimeColumn("pose", sequence=[len(plan.curve) - 1])]
            for name, value, colour in (("verified", verification["planned_mm"], [20, 150, 60]), ("random_median", verification["random_median_mm"], [140, 140, 140])):
                if value is None:  # --random-sets 0
                    continue
                rec.send_columns(f"plan/curve/{name}", indexes=last, columns=rr.Scalars.columns(scalars=[value]))
                rec.log(f"plan/curve/{name}", rr.SeriesPoints(names=name, colors=[colour], marker_sizes=[8.0]), static=True)
        q = robot.q_from_file(campaign.poses_deg)
        log_arm(rec, "world/robot/plan", robot, np.zeros(4 * robot.n_joints), q, [240, 120, 20])
        tracker = np.asarray(campaign.sight.tracker_mm, float)
        rec.log("plan/tracker", rr.Points3D([tracker], radii=[60.0], colors=[[50, 50, 60]], labels=["tracker"]), static=True)
        frames = kinematics.frames(robot, np.zeros(4 * robot.n_joints), q)
        target = np.einsum("nij,j->ni", frames[:, -1, :3, :3], robot.tool) + frames[:, -1, :3, 3]
        strips = [np.stack([tracker, t]) for t in target]
        rec.send_columns("plan/beam", indexes=[rr.TimeColumn("pose", sequence=np.arange(len(q)))],
                         columns=rr.LineStrips3D.columns(strips=strips).partition(np.ones(len(q), int)))
        rec.log("plan/beam", rr.LineStrips3D.from_fields(colors=[[230, 30, 30]], radii=[2.0]), static=True)
