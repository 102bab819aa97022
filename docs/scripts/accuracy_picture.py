"""docs/img/accuracy-cube.png: the ISO 9283 cube in the simulated world, attained points before / after compensation.

    calsim accuracy --out acc.json
    MUJOCO_GL=egl python docs/scripts/accuracy_picture.py acc.json docs/img/accuracy-cube.png

The actual arm (realistic errors, seed 0), see-through, stands at the compensated command of P1; the cube's
edges are thin grey capsules; each attained point (30 cycles x 5 points) is a small sphere at the
commanded point + 200 x its deviation: grey before calibration (nominal commands), orange with
compensation. Black: the commanded points.
"""

from __future__ import annotations

import json
import sys

import mujoco
import numpy as np
import PIL.Image

from calsim.cli.accuracy_recording import MAGNIFY, cube_edges
from calsim.models.error_sets import make_world
from calsim.models.mjcf import MM
from calsim.models.mjcf_view import _look_at, viewing_spec
from calsim.models.robot import load_robot
from calsim.sim.tracker import TrackerPlacement

COLORS = {"nominal": [0.45, 0.45, 0.45, 1.0], "compensated": [1.0, 0.45, 0.05, 1.0]}


def main(doc_path: str, out: str) -> None:
    doc = json.load(open(doc_path))
    world = make_world(doc["world"]["errors"], load_robot("kr10-paper"), seed=doc["world"]["seed"])
    tracker = TrackerPlacement()
    spec = viewing_spec(world, tracker.position_mm, tracker.rotation)
    spec.material("floor").reflectance = 0.0  # no mirrored cube
    spec.geom("target_marker").rgba = [0, 0, 0, 0]  # it would hide P1
    spec.light("key").castshadow = False  # the cube's shadow on the floor reads as a second cube
    for geom in spec.geoms:
        if geom.type == mujoco.mjtGeom.mjGEOM_CAPSULE:  # the arm, see-through: it stands at P1
            geom.rgba = [0.95, 0.45, 0.1, 0.3]
    points = np.asarray(doc["points_mm"], float)
    for a, b in cube_edges(doc["cube"]["centre_mm"], doc["cube"]["side_mm"]):
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=np.concatenate([a, b]) * MM, size=[0.003, 0, 0], rgba=[0.3, 0.3, 0.3, 1], contype=0, conaffinity=0)
    for p in points:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=p * MM, size=[0.012, 0, 0], rgba=[0, 0, 0, 1], contype=0, conaffinity=0)
    for name, color in COLORS.items():
        reached = np.asarray(doc["sets"][name]["attained_mm"], float).reshape(-1, len(points), 3)
        for row in reached:
            for p, r in zip(points, row):
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=(p + MAGNIFY * (r - p)) * MM, size=[0.008, 0, 0], rgba=color, contype=0, conaffinity=0)
    eye, look = np.array([1.9, -1.15, 1.2]), np.array([1.0, 0.0, 0.68])
    spec.worldbody.add_camera(name="cube", pos=eye, quat=_look_at(eye, look), fovy=40.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[: world.n_joints] = np.radians(doc["sets"]["compensated"]["commands_deg"][0])
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, 720, 960)
    renderer.update_scene(data, "cube")
    PIL.Image.fromarray(renderer.render()).save(out)


if __name__ == "__main__":
    main(*sys.argv[1:3])
