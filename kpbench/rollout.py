"""Episodes of random actions in a task, as the pictures people look at (``kpbench render``,
``kpbench detector video``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from kpbench import media
from kpbench.env import KeypointEnv, make

# What to keep of a state: (env, observation, info) -> an image.
Picture = Callable[[KeypointEnv, np.ndarray, dict], np.ndarray]


@dataclasses.dataclass(frozen=True)
class Rollout:
    """The pictures of an episode, and the task's frame rate to play them at."""

    task_id: str
    frames: list[np.ndarray]
    fps: int


def rendered(env: KeypointEnv, observation: np.ndarray, info: dict) -> np.ndarray:
    """The env's frame, as it renders it."""
    return env.render()


def with_keypoints(scale: int, overlay: bool = True) -> Picture:
    """A picture of the frame upscaled by ``scale``, with the keypoints drawn when ``overlay``:
    on learned-kp tasks the detector's, which is what the policy sees, on the others the truth."""

    def picture(env: KeypointEnv, observation: np.ndarray, info: dict) -> np.ndarray:
        frame = env.render()
        if not overlay:
            return media.upscale(frame, scale)
        points = env.observed_keypoints_2d(observation)
        return media.overlay_keypoints(frame, info["keypoints_2d"] if points is None else points, scale)

    return picture


def random_rollout(
    task_id: str,
    steps: int,
    seed: int = 0,
    picture: Picture = rendered,
    every_step: bool = True,
    progress: bool = False,
) -> Rollout:
    """Resets ``task_id`` with ``seed`` and takes ``steps`` uniformly random actions (seeded
    ``seed``), resetting whenever an episode ends. Returns the ``picture`` of the first state and
    of each state a step reached (``steps + 1`` frames), or with ``every_step=False`` only that of
    the state the env is in at the end."""
    env = make(task_id)
    try:
        env.action_space.seed(seed)
        observation, info = env.reset(seed=seed)
        frames = [picture(env, observation, info)] if every_step else []
        for _ in tqdm(range(steps), desc=f"render {env.task_spec.id}", unit="step", disable=not progress):
            observation, _, terminated, truncated, info = env.step(env.action_space.sample())
            if every_step:
                frames.append(picture(env, observation, info))
            if terminated or truncated:
                observation, info = env.reset()
        if not every_step:
            frames.append(picture(env, observation, info))
        return Rollout(env.task_spec.id, frames, env.metadata["render_fps"])
    finally:
        env.close()
