"""The Rerun recording of ``calsim accuracy``: the test cube, the commanded and the attained points.

Entity paths (static, one 3-D view):

    accuracy/cube                         the ISO 9283 test cube's 12 edges, mm, robot base frame
    accuracy/commanded                    P1..P5 (or the user's targets), labelled
    accuracy/attained/<set>               every attained point of every cycle, its deviation from the
                                          commanded point magnified MAGNIFY times (the errors are
                                          0.02-1 mm on a 400 mm cube)
    accuracy/barycentre/<set>             the barycentres, magnified the same way
    world/robot/compensated               the calibrated arm at the compensated commands, ``point`` timeline
    accuracy/table                        the AP / RP table (Markdown)

<set>: nominal, geometric, compensated (optim/studies/accuracy.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .recording import LINK_RADIUS_MM, recording

MAGNIFY = 200.0
SET_COLORS = {"nominal": [150, 150, 150], "geometric": [70, 110, 240], "compensated": [240, 120, 20]}


def cube_edges(centre_mm, side_mm: float) -> list[np.ndarray]:
    """12 segments (2, 3) of an axis-aligned cube, mm."""
    h = 0.5 * side_mm
    corners = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)]) + np.asarray(centre_mm, float)
    return [corners[[a, b]] for a in range(8) for b in range(a + 1, 8) if np.count_nonzero(corners[a] != corners[b]) == 1]


def accuracy_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/", contents=["+ /accuracy/**", "+ /world/**"], name=f"ISO 9283 cube: attained points, deviations x{MAGNIFY:g}"),
            rrb.TextDocumentView(origin="accuracy/table", name="AP / RP"),
            column_shares=[3, 1],
        ),
        collapse_panels=True,
    )


def write_accuracy_recording(path: Path, doc: dict, table_md: str, arm=None, cube=None) -> None:
    """``doc``: the accuracy document; ``arm``: the calibrated arm (models/calibrated.py) to draw; ``cube``: (centre, side) or None."""
    with recording(path, kind="run") as rec:
        rec.send_blueprint(accuracy_blueprint(), make_active=False, make_default=True)
        points = np.asarray(doc["points_mm"], float)
        if cube is not None:
            rec.log("accuracy/cube", rr.LineStrips3D(cube_edges(*cube), colors=[[60, 60, 60]], radii=[1.5]), static=True)
        rec.log("accuracy/commanded", rr.Points3D(points, labels=[f"P{i + 1}" for i in range(len(points))], radii=[6.0], colors=[[20, 20, 20]]), static=True)
        for name, s in doc["sets"].items():
            reached = np.asarray(s["attained_mm"], float)  # (cycles, P, 3)
            shown = points + MAGNIFY * (reached - points)
            rec.log(f"accuracy/attained/{name}", rr.Points3D(shown.reshape(-1, 3), colors=[SET_COLORS.get(name, [0, 0, 0])], radii=[2.0]), static=True)
            bary = np.array([p["barycentre_mm"] for p in s["per_point"]])
            rec.log(f"accuracy/barycentre/{name}", rr.Points3D(points + MAGNIFY * (bary - points), colors=[SET_COLORS.get(name, [0, 0, 0])], radii=[5.0],
                                                               labels=[f"{name} AP {p['AP_mm']:.3f} mm" for p in s["per_point"]]), static=True)
        if arm is not None:
            q = np.radians(np.asarray(doc["sets"]["compensated"]["commands_deg"], float))
            frames = arm.frames(q)
            target = np.einsum("nij,j->ni", frames[:, -1, :3, :3], arm.nominal.tool) + frames[:, -1, :3, 3]
            strips = np.concatenate([frames[:, :, :3, 3], target[:, None, :]], axis=1)
            rec.send_columns("world/robot/compensated/links", indexes=[rr.TimeColumn("point", sequence=np.arange(len(q)))],
                             columns=rr.LineStrips3D.columns(strips=list(strips)).partition(np.ones(len(q), int)))
            rec.log("world/robot/compensated/links", rr.LineStrips3D.from_fields(colors=[[240, 120, 20]], radii=[LINK_RADIUS_MM["nominal"]]), static=True)
        rec.log("accuracy/table", rr.TextDocument(table_md, media_type=rr.MediaType.MARKDOWN), static=True)
