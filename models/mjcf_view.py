"""The MuJoCo scene for people to look at: the measuring world plus lights, camera and markers.

``calsim export-mjcf`` writes this. Everything added here is visual only (no contacts, no mass,
no joints), so the arm's kinematics are those of ``mjcf.build_spec``; but the XML keeps about six
significant digits, so the exported file is for viewing, never for measuring.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .mjcf import MM, TARGET_SITE, add_tracker, build_spec, link_name, qpos, rotation_to_quat
from .world import World

CAMERA = "overview"
VIEW_KEY = "view"  # a keyframe with the arm bent over its working volume
VIEW_POSE_DEG = (20.0, -60.0, 70.0, 30.0, 40.0, 0.0)  # joint variables of a 6-axis arm; clipped to its ranges
TARGET_MARKER = "target_marker"
OFFSCREEN_PX = (1280, 960)  # framebuffer large enough for 960 x 720 renders
MARKER_RADIUS_M = 0.045  # larger than the flange capsule (0.03 m), so the target shows at any tool offset
CAMERA_EYE_M = (1.25, -2.3, 1.45)  # in front of the arm, to the side: the arm, its reach and the tracker
CAMERA_LOOK_AT_M = (1.0, 0.45, 0.6)


def _look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera orientation (wxyz) looking from eye to target with world z up (camera looks along -z)."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return rotation_to_quat(np.column_stack([right, up, -forward]))


def viewing_spec(world: World, tracker_position_mm, tracker_rotation: np.ndarray, spec: mujoco.MjSpec | None = None) -> mujoco.MjSpec:
    """MjSpec of the actual arm with the tracker body, lights, a target marker and a named camera.

    ``spec``: the arm's own spec to decorate (default ``build_spec(world)``; the calibrated arm's
    export passes models/mjcf_export.arm_spec)."""
    spec = build_spec(world) if spec is None else spec
    spec.visual.global_.offwidth, spec.visual.global_.offheight = OFFSCREEN_PX
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.add_texture(
        name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.55, 0.65, 0.8], rgb2=[0.1, 0.1, 0.15], width=256, height=256,
    )
    spec.add_texture(
        name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.62, 0.62, 0.6], rgb2=[0.5, 0.5, 0.48], width=512, height=512,
    )
    floor_material = spec.add_material(name="floor", texrepeat=[6, 6])
    floor_material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    floor = spec.geom("floor")
    floor.material, floor.rgba = "floor", [1, 1, 1, 1]
    spec.worldbody.add_light(name="key", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[1.0, -1.0, 4.0], dir=[-0.3, 0.4, -1.0], diffuse=[0.55, 0.55, 0.55], castshadow=True)
    spec.worldbody.add_light(name="fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=[-2.0, 2.0, 3.0], dir=[0.5, -0.3, -1.0], diffuse=[0.3, 0.3, 0.35], castshadow=False)
    add_tracker(spec, tracker_position_mm, tracker_rotation)
    stand_top = np.asarray(tracker_position_mm, float) * MM - [0.0, 0.0, 0.15]
    if stand_top[2] > 0:  # the tracker's stand, down to the floor
        spec.worldbody.add_geom(
            name="tracker_stand", type=mujoco.mjtGeom.mjGEOM_CYLINDER, fromto=np.concatenate([stand_top, [stand_top[0], stand_top[1], 0.0]]),
            size=[0.025, 0, 0], rgba=[0.3, 0.3, 0.32, 1], contype=0, conaffinity=0,
        )
    flange = spec.body(link_name(world.n_joints))
    flange.add_geom(
        name=TARGET_MARKER, type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=world.robot.tool * MM, size=[MARKER_RADIUS_M, 0, 0],
        rgba=[0.1, 0.6, 1.0, 1.0], contype=0, conaffinity=0, density=0.0,
    )
    eye, target = np.array(CAMERA_EYE_M), np.array(CAMERA_LOOK_AT_M)
    spec.worldbody.add_camera(name=CAMERA, pos=eye, quat=_look_at(eye, target), fovy=45.0)
    spec.site(TARGET_SITE).rgba = [0.1, 0.6, 1.0, 1.0]
    pose = np.zeros(world.n_joints)
    pose[: min(6, world.n_joints)] = np.radians(VIEW_POSE_DEG[: world.n_joints])
    pose = np.where(world.robot.prismatic, 0.0, pose)  # a slide rests at 0 mm, not at an angle
    spec.add_key(name=VIEW_KEY, qpos=qpos(world.robot, np.clip(pose, world.robot.limits[:, 0], world.robot.limits[:, 1])))
    return spec
