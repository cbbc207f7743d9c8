"""Cheetah: dm_control's cheetah-run dynamics and reward, seen from its ``side`` camera."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from kpbench.domain import Domain, Keypoint

if TYPE_CHECKING:  # imported where used: naming the domains (kpbench list, --help) loads no dm_control
    from dm_control.suite import base
    from dm_control.suite import cheetah as suite_cheetah

NAME = "cheetah"
CONTROL_TIMESTEP = 0.01  # one physics step per control step, as in dm_control's cheetah-run

# Every joint position but the unbounded horizontal root position "rootx", in model order.
JOINT_POSITIONS = ("rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")

# Joints and the extremities of the limbs; toe and head offsets are the far ends of the foot and
# head capsules.
KEYPOINTS = (
    Keypoint("head", "torso", (0.715, 0.0, 0.196)),
    Keypoint("back_hip", "bthigh"),
    Keypoint("back_knee", "bshin"),
    Keypoint("back_ankle", "bfoot"),
    Keypoint("back_toe", "bfoot", (0.054, 0.0, -0.188)),
    Keypoint("front_hip", "fthigh"),
    Keypoint("front_knee", "fshin"),
    Keypoint("front_ankle", "ffoot"),
    Keypoint("front_toe", "ffoot", (0.084, 0.0, -0.128)),
)


def model_and_assets() -> tuple[str, dict[str, bytes]]:
    """dm_control's own cheetah XML and its shared assets (skybox, materials, visual)."""
    from dm_control.suite import cheetah as suite_cheetah
    from dm_control.suite import common

    return suite_cheetah.get_model_and_assets()[0], dict(common.ASSETS)


def physics_from_xml(xml: str, assets: dict[str, bytes]) -> suite_cheetah.Physics:
    """dm_control's cheetah ``Physics`` of ``xml``."""
    from dm_control.suite import cheetah as suite_cheetah

    return suite_cheetah.Physics.from_xml_string(xml, assets)


def make_task(random: np.random.RandomState) -> base.Task:
    """dm_control's cheetah-run task (reward: forward speed, saturating at 10 m/s)."""
    from dm_control.suite import cheetah as suite_cheetah

    return suite_cheetah.Cheetah(random=random)


DOMAIN = Domain(
    name=NAME,
    suite_task="run",
    control_timestep=CONTROL_TIMESTEP,
    episode_steps=1000,
    camera="side",
    floor_geom="ground",
    joint_positions=JOINT_POSITIONS,
    keypoints=KEYPOINTS,
    pose_root_ranges={"rootx": (0.0, 20.0), "rootz": (-0.25, 0.25), "rooty": (-0.5, 0.5)},
    model_and_assets=model_and_assets,
    physics_from_xml=physics_from_xml,
    make_task=make_task,
)
