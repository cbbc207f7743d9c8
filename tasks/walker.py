"""Walker: dm_control's walker-walk dynamics and reward, seen from its ``side`` camera."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

import numpy as np

from kpbench.domain import Domain, Keypoint

if TYPE_CHECKING:  # imported where used: naming the domains (kpbench list, --help) loads no dm_control
    from dm_control.suite import base
    from dm_control.suite import walker as suite_walker

NAME = "walker"
CONTROL_TIMESTEP = 0.025  # ten physics steps of 2.5 ms, as in dm_control's walker-walk
WALK_SPEED = 1.0  # m/s, dm_control's walker-walk target

# Every joint position but "rootx". dm_control's walker orders its root joints rootz, rootx,
# rooty, so qpos[1:] would be wrong here: joints are selected by name.
JOINT_POSITIONS = ("rootz", "rooty", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee", "left_ankle")

# dm_control draws both legs alike, so no detector could tell left from right in the side view.
# Gym's Walker2d, which the study used, draws the left leg in this colour; so does kpbench.
LEFT_LEG_GEOMS = ("left_thigh", "left_leg", "left_foot")
LEFT_LEG_RGBA = (0.7, 0.3, 0.6, 1.0)

# Both hips sit at the bottom of the torso, one point in the side view; knees and ankles are where
# the joints are, toes the fronts of the feet.
KEYPOINTS = (
    Keypoint("head", "torso", (0.0, 0.0, 0.3)),
    Keypoint("hip", "torso", (0.0, 0.0, -0.3)),
    Keypoint("right_knee", "right_leg", (0.0, 0.0, 0.25)),
    Keypoint("right_ankle", "right_foot", (-0.06, 0.0, 0.0)),
    Keypoint("right_toe", "right_foot", (0.1, 0.0, 0.0)),
    Keypoint("left_knee", "left_leg", (0.0, 0.0, 0.25)),
    Keypoint("left_ankle", "left_foot", (-0.06, 0.0, 0.0)),
    Keypoint("left_toe", "left_foot", (0.1, 0.0, 0.0)),
)


def model_and_assets() -> tuple[str, dict[str, bytes]]:
    """dm_control's own walker XML, its left leg recoloured, and its shared assets (skybox,
    materials, visual)."""
    from dm_control.suite import common
    from dm_control.suite import walker as suite_walker

    return colour_left_leg(suite_walker.get_model_and_assets()[0]), dict(common.ASSETS)


def colour_left_leg(xml: str) -> str:
    """``xml`` with the left leg's geoms in ``LEFT_LEG_RGBA`` (an explicit geom rgba takes
    precedence over the geom's material in MuJoCo)."""
    root = ET.fromstring(xml)
    geoms = {geom.get("name"): geom for geom in root.iter("geom")}
    for name in LEFT_LEG_GEOMS:
        geoms[name].set("rgba", " ".join(map(str, LEFT_LEG_RGBA)))
    return ET.tostring(root, encoding="unicode")


def physics_from_xml(xml: str, assets: dict[str, bytes]) -> suite_walker.Physics:
    """dm_control's walker ``Physics`` of ``xml``."""
    from dm_control.suite import walker as suite_walker

    return suite_walker.Physics.from_xml_string(xml, assets)


def make_task(random: np.random.RandomState) -> base.Task:
    """dm_control's walker-walk task (reward: upright, torso height, speed towards 1 m/s)."""
    from dm_control.suite import walker as suite_walker

    return suite_walker.PlanarWalker(move_speed=WALK_SPEED, random=random)


DOMAIN = Domain(
    name=NAME,
    suite_task="walk",
    control_timestep=CONTROL_TIMESTEP,
    episode_steps=1000,
    camera="side",
    floor_geom="floor",
    joint_positions=JOINT_POSITIONS,
    keypoints=KEYPOINTS,
    # rootz from the initial torso height of 1.3 m: standing, leaning, lying.
    pose_root_ranges={"rootx": (0.0, 20.0), "rootz": (-1.0, 0.05), "rooty": (-1.6, 1.6)},
    model_and_assets=model_and_assets,
    physics_from_xml=physics_from_xml,
    make_task=make_task,
)
