"""The observation-provider contract: a space, a per-step value, and a batched form for vector
envs. A provider reads only a ``StepView`` and the ``Robot`` of its env."""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from gymnasium import spaces

from kpbench.errors import InvalidArgumentError

if TYPE_CHECKING:
    from kpbench.robot import Robot, Sizes
    from kpbench.spec import TaskSpec


@dataclasses.dataclass(slots=True)
class StepView:
    """What one env exposes to a provider after a step, beside its ``Robot``: the true keypoints
    and the frame, if the provider asked for one."""

    state: np.ndarray  # qpos, qvel, act: as in info["state"]
    keypoints_camera: np.ndarray | None  # (K, 3); None for a provider that does not read them
    frame: np.ndarray | None


class ObservationProvider(abc.ABC):
    """Turns a ``StepView`` into an observation.

    A provider that reads the frame through a network sets ``needs_weights``: its tasks' specs
    then pin the weights (``TaskSpec.weights_sha256``), and ``make(..., weights=FOLDER)`` swaps
    them.
    """

    name: ClassVar[str]
    needs_frame: ClassVar[bool] = False
    needs_weights: ClassVar[bool] = False
    # False: the provider never reads ``StepView.keypoints_camera``, so the env leaves it None and
    # computes the keypoints only if ``info`` is read (they cost a few us of a 100 us step).
    reads_keypoints: ClassVar[bool] = True

    def __init__(self, robot: Robot, task: TaskSpec, weights: str | None = None) -> None:
        self.robot = robot
        self.task = task
        self.space = self.make_space()

    @classmethod
    @abc.abstractmethod
    def space_for(cls, task: TaskSpec, sizes: Sizes) -> spaces.Box:
        """The observation space of ``task`` on a model of ``sizes``."""

    def make_space(self) -> spaces.Box:
        """This provider's observation space (``space_for`` its task and robot)."""
        return self.space_for(self.task, self.robot.sizes)

    @abc.abstractmethod
    def observe(self, view: StepView) -> np.ndarray:
        """The observation of one step."""

    def observe_batch(self, views: Sequence[StepView]) -> np.ndarray:
        """One observation per env, stacked; providers with a network override this to batch the call."""
        return np.stack([self.observe(view) for view in views])

    def keypoints_2d(self, observation: np.ndarray) -> np.ndarray | None:
        """The (K, 2) pixel keypoints that ``observation`` holds, if it holds image keypoints."""
        return None

    @classmethod
    def with_weights(cls, task: TaskSpec, folder: str) -> TaskSpec:
        """``task`` with its pinned weights replaced by those in ``folder``."""
        raise InvalidArgumentError(f"{task.id}: only tasks whose observation comes from a detector take weights=")

    @classmethod
    def with_confidence(cls, task: TaskSpec) -> TaskSpec:
        """``task`` with the detector's keypoint confidences appended to the observation."""
        raise InvalidArgumentError(
            f"{task.id}: only tasks whose observation comes from a detector take include_confidence="
        )


def vector_space(dims: int) -> spaces.Box:
    """An unbounded float32 vector space of ``dims`` entries."""
    return spaces.Box(-np.inf, np.inf, (dims,), np.float32)
