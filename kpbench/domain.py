"""The domain contract: what kpbench needs to know about a robot, as one typed, frozen record.

A domain module in ``tasks/`` (``tasks/cheetah.py``, ``tasks/walker.py``) fills one ``Domain``
and names it ``DOMAIN``; nothing else in kpbench names a robot. Sizes (joints, actions, frame)
are read from the compiled model and the task spec, never assumed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np


@dataclasses.dataclass(frozen=True)
class Keypoint:
    """A ground-truth keypoint: a point fixed in one body, ``offset`` metres in its frame."""

    name: str
    body: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True, eq=False)
class Domain:
    """One robot: dm_control dynamics and reward, the joints and keypoints kpbench observes, its
    camera and floor. Two domains are equal only if they are the same record."""

    name: str
    suite_task: str  # the dm_control suite task whose dynamics and reward these are
    control_timestep: float  # seconds per env step
    episode_steps: int
    camera: str  # the tracking camera every frame and every keypoint projection uses
    floor_geom: str  # hidden on the black background (collisions unchanged)
    joint_positions: tuple[str, ...]  # the ``joints`` observation's positions, in this order
    keypoints: tuple[Keypoint, ...]
    # Root ranges of the "pose" dataset source (rootx in metres, rootz in metres from the initial
    # torso height, rooty in radians); the other joints are drawn within their limits.
    pose_root_ranges: Mapping[str, tuple[float, float]]
    model_and_assets: Callable[[], tuple[str, dict[str, bytes]]]  # MJCF XML and the assets it names
    physics_from_xml: Callable[[str, dict[str, bytes]], Any]  # a dm_control ``Physics``
    make_task: Callable[[np.random.RandomState], Any]  # a dm_control ``base.Task``

    def __post_init__(self) -> None:
        object.__setattr__(self, "pose_root_ranges", MappingProxyType(dict(self.pose_root_ranges)))
        object.__setattr__(self, "joint_positions", tuple(self.joint_positions))
        keypoints = tuple(k if isinstance(k, Keypoint) else Keypoint(*k) for k in self.keypoints)
        object.__setattr__(self, "keypoints", keypoints)
        if not self.keypoints or not self.joint_positions:
            raise ValueError(f"domain {self.name!r} declares no keypoints or no joints")
        names = [k.name for k in self.keypoints]
        if len(set(names)) != len(names):
            raise ValueError(f"domain {self.name!r} declares a keypoint name twice: {names}")

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """The keypoints' names, in declaration order (the order of every keypoint array)."""
        return tuple(k.name for k in self.keypoints)
