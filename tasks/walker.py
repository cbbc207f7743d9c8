"""Walker: dm_control's walker-walk dynamics and reward, seen from its ``side`` camera."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from dm_control.suite import base, common
from dm_control.suite import walker as suite_walker

NAME = "walker"
SUITE_TASK = "walk"
CONTROL_TIMESTEP = 0.025  # ten physics steps of 2.5 ms, as in dm_control's walker-walk
EPISODE_STEPS = 1000
CAMERA = "side"
FLOOR_GEOM = "floor"
WALK_SPEED = 1.0  # m/s, dm_control's walker-walk target

# Every joint position but "rootx". dm_control's walker orders its root joints rootz, rootx,
# rooty, so qpos[1:] would be wrong here: joints are selected by name.
JOINT_POSITIONS = (
    "rootz",
    "rooty",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
)

# Root ranges of the "pose" dataset source (rootx in metres, rootz in metres from the initial
# torso height of 1.3 m, rooty in radians: standing, leaning, lying); joints within their limits.
POSE_ROOT_RANGES = {"rootx": (0.0, 20.0), "rootz": (-1.0, 0.05), "rooty": (-1.6, 1.6)}

# dm_control draws both legs alike, so no detector could tell left from right in the side view.
# Gym's Walker2d, which the study used, draws the left leg in this colour; so does kpbench.
LEFT_LEG_GEOMS = ("left_thigh", "left_leg", "left_foot")
LEFT_LEG_RGBA = (0.7, 0.3, 0.6, 1.0)

# (name, body, offset in the body's frame, metres). Both hips sit at the bottom of the torso,
# one point in the side view; knees and ankles are where the joints are, toes the fronts of feet.
KEYPOINTS = (
    ("head", "torso", (0.0, 0.0, 0.3)),
    ("hip", "torso", (0.0, 0.0, -0.3)),
    ("right_knee", "right_leg", (0.0, 0.0, 0.25)),
    ("right_ankle", "right_foot", (-0.06, 0.0, 0.0)),
    ("right_toe", "right_foot", (0.1, 0.0, 0.0)),
    ("left_knee", "left_leg", (0.0, 0.0, 0.25)),
    ("left_ankle", "left_foot", (-0.06, 0.0, 0.0)),
    ("left_toe", "left_foot", (0.1, 0.0, 0.0)),
)


def model_and_assets() -> tuple[str, dict[str, bytes]]:
    """dm_control's own walker XML, its left leg recoloured, and its shared assets (skybox,
    materials, visual)."""
    return colour_left_leg(suite_walker.get_model_and_assets()[0]), dict(common.ASSETS)


def colour_left_leg(xml: str) -> str:
    """An explicit geom rgba takes precedence over the geom's material in MuJoCo."""
    root = ET.fromstring(xml)
    geoms = {geom.get("name"): geom for geom in root.iter("geom")}
    for name in LEFT_LEG_GEOMS:
        geoms[name].set("rgba", " ".join(map(str, LEFT_LEG_RGBA)))
    return ET.tostring(root, encoding="unicode")


def physics_from_xml(xml: str, assets: dict[str, bytes]) -> suite_walker.Physics:
    return suite_walker.Physics.from_xml_string(xml, assets)


def make_task(random: np.random.RandomState) -> base.Task:
    return suite_walker.PlanarWalker(move_speed=WALK_SPEED, random=random)
