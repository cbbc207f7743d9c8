"""Cheetah: dm_control's cheetah-run dynamics and reward, seen from its ``side`` camera."""

from __future__ import annotations

import numpy as np
from dm_control.suite import base, common
from dm_control.suite import cheetah as suite_cheetah

NAME = "cheetah"
SUITE_TASK = "run"
CONTROL_TIMESTEP = 0.01  # one physics step per control step, as in dm_control's cheetah-run
EPISODE_STEPS = 1000
CAMERA = "side"
FLOOR_GEOM = "ground"

# Every joint position but the unbounded horizontal root position "rootx", in model order.
JOINT_POSITIONS = ("rootz", "rooty", "bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")

# Root ranges of the "pose" dataset source (rootx in metres, rootz in metres from the initial
# torso height, rooty in radians); the joints are drawn within their limits.
POSE_ROOT_RANGES = {"rootx": (0.0, 20.0), "rootz": (-0.25, 0.25), "rooty": (-0.5, 0.5)}

# (name, body, offset in the body's frame, metres): joints and the extremities of the limbs.
# Toe and head offsets are the far ends of the foot and head capsules.
KEYPOINTS = (
    ("head", "torso", (0.715, 0.0, 0.196)),
    ("back_hip", "bthigh", (0.0, 0.0, 0.0)),
    ("back_knee", "bshin", (0.0, 0.0, 0.0)),
    ("back_ankle", "bfoot", (0.0, 0.0, 0.0)),
    ("back_toe", "bfoot", (0.054, 0.0, -0.188)),
    ("front_hip", "fthigh", (0.0, 0.0, 0.0)),
    ("front_knee", "fshin", (0.0, 0.0, 0.0)),
    ("front_ankle", "ffoot", (0.0, 0.0, 0.0)),
    ("front_toe", "ffoot", (0.084, 0.0, -0.128)),
)


def model_and_assets() -> tuple[str, dict[str, bytes]]:
    """dm_control's own cheetah XML and its shared assets (skybox, materials, visual)."""
    return suite_cheetah.get_model_and_assets()[0], dict(common.ASSETS)


def physics_from_xml(xml: str, assets: dict[str, bytes]) -> suite_cheetah.Physics:
    return suite_cheetah.Physics.from_xml_string(xml, assets)


def make_task(random: np.random.RandomState) -> base.Task:
    return suite_cheetah.Cheetah(random=random)
