"""Observations read from the physics state: joint angles, and ground-truth keypoints."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from gymnasium import spaces

from kpbench.observations.base import ObservationProvider, StepView, vector_space

if TYPE_CHECKING:
    from kpbench.robot import Sizes
    from kpbench.spec import TaskSpec


class Joints(ObservationProvider):
    """Joint positions (no ``rootx``) and all joint velocities: the study's "true joints"."""

    name = "joints"
    reads_keypoints = False

    @classmethod
    def space_for(cls, task: TaskSpec, sizes: Sizes) -> spaces.Box:
        return vector_space(sizes.joints + sizes.nv)

    def observe(self, view: StepView) -> np.ndarray:
        return view.state[self.robot.joint_state_index].astype(np.float32)


class TrueKeypoints(ObservationProvider):
    """Ground-truth 3D keypoints in the tracking camera's frame and all joint velocities."""

    name = "true-kp"

    @classmethod
    def space_for(cls, task: TaskSpec, sizes: Sizes) -> spaces.Box:
        return vector_space(3 * sizes.keypoints + sizes.nv)

    def observe(self, view: StepView) -> np.ndarray:
        velocities = view.state[self.robot.velocity_slice]
        return np.concatenate((view.keypoints_camera.ravel(), velocities), dtype=np.float32)
