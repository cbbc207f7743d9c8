"""Observation providers: what a policy sees. Each is one small class with a space, a per-step
value, and a batched form for vector envs; ``PROVIDERS`` is the plug-in point (``learned-kp`` is
one more entry, registered by the detector package)."""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from gymnasium import spaces

from kpbench.robot import Robot

if TYPE_CHECKING:
    from kpbench.registry import TaskSpec


@dataclasses.dataclass(slots=True)
class StepView:
    """What one env exposes to a provider after a step, beside its ``Robot``: the true keypoints
    and the frame, if the provider asked for one."""

    state: np.ndarray  # qpos, qvel, act: as in info["state"]
    keypoints_camera: np.ndarray  # (K, 3)
    frame: np.ndarray | None


class ObservationProvider(abc.ABC):
    """Turns a ``StepView`` into an observation.

    A provider that reads the frame through a network sets ``needs_detector``: its tasks' specs
    then pin the weights (``TaskSpec.detector``), and ``make(..., detector=PATH)`` swaps them.
    """

    name: ClassVar[str]
    needs_frame: ClassVar[bool] = False
    needs_detector: ClassVar[bool] = False

    def __init__(self, robot: Robot, task: TaskSpec, detector: str | None = None) -> None:
        self.robot = robot
        self.task = task
        self.space = self.make_space()

    @abc.abstractmethod
    def make_space(self) -> spaces.Box: ...

    @abc.abstractmethod
    def observe(self, view: StepView) -> np.ndarray: ...

    def observe_batch(self, views: Sequence[StepView]) -> np.ndarray:
        """One observation per env; providers with a network override this to batch the call."""
        return np.stack([self.observe(view) for view in views])

    def keypoints_2d(self, observation: np.ndarray) -> np.ndarray | None:
        """The (K, 2) pixel keypoints that ``observation`` holds, if it holds image keypoints."""
        return None

    @classmethod
    def with_detector(cls, task: TaskSpec, detector: str) -> TaskSpec:
        """``task`` with its pinned detector replaced by the weights at ``detector``."""
        raise ValueError(f"{task.id}: only tasks whose observation comes from a detector take detector=")

    @classmethod
    def with_confidence(cls, task: TaskSpec) -> TaskSpec:
        """``task`` with the detector's keypoint confidences appended to the observation."""
        raise ValueError(f"{task.id}: only tasks whose observation comes from a detector take include_confidence=")


def _vector_space(dims: int) -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, (dims,), np.float32)


class Joints(ObservationProvider):
    """Joint positions (no ``rootx``) and all joint velocities: the study's "true joints"."""

    name = "joints"

    def make_space(self) -> spaces.Box:
        return _vector_space(len(self.robot.joint_names) + self.robot.nv)

    def observe(self, view: StepView) -> np.ndarray:
        return view.state[self.robot.joint_state_index].astype(np.float32)


class TrueKeypoints(ObservationProvider):
    """Ground-truth 3D keypoints in the tracking camera's frame and all joint velocities."""

    name = "true-kp"

    def make_space(self) -> spaces.Box:
        return _vector_space(3 * self.robot.num_keypoints + self.robot.nv)

    def observe(self, view: StepView) -> np.ndarray:
        velocities = view.state[self.robot.velocity_slice]
        return np.concatenate((view.keypoints_camera.ravel(), velocities), dtype=np.float32)


class Pixels(ObservationProvider):
    """The RGB frame from the tracking camera."""

    name = "pixels"
    needs_frame = True

    def make_space(self) -> spaces.Box:
        return spaces.Box(0, 255, (self.robot.height, self.robot.width, 3), np.uint8)

    def observe(self, view: StepView) -> np.ndarray:
        return view.frame


PROVIDERS: dict[str, type[ObservationProvider]] = {}


def register_provider(provider: type[ObservationProvider]) -> type[ObservationProvider]:
    """Adds an observation type; the registry makes ids for it on every domain and background."""
    if provider.name in PROVIDERS:
        raise ValueError(f"observation provider {provider.name!r} is registered already")
    PROVIDERS[provider.name] = provider
    return provider


for _provider in (Joints, TrueKeypoints, Pixels):
    register_provider(_provider)
