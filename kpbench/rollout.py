"""Episodes of a task, with random actions or a policy's, as the pictures people look at
(``kpbench render``, ``kpbench detector video``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from kpbench import media, registry
from kpbench.aligned import AlignedEnv, observation_key
from kpbench.env import KeypointEnv, make
from kpbench.errors import InvalidArgumentError
from kpbench.observations import PROVIDERS

# What to keep of a state: (env, observation, info) -> an image.
Picture = Callable[[KeypointEnv, np.ndarray, dict], np.ndarray]
# What to do in a state: one observation -> one action.
Act = Callable[[np.ndarray], np.ndarray]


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
    env.action_space.seed(seed)
    return _rollout(
        env, env, lambda o: o, lambda o: env.action_space.sample(), steps, seed, picture, every_step, progress
    )


def policy_rollout(
    task_id: str,
    act: Act,
    steps: int,
    seed: int = 0,
    picture: Picture = rendered,
    every_step: bool = True,
    progress: bool = False,
    acts_on: str | None = None,
) -> Rollout:
    """``random_rollout``, but ``act`` chooses each action (clipped to [-1, 1]) from the
    observation of ``acts_on``: a task of the same robot and scene that needs no frame (joints,
    true-kp), stepped alongside ``task_id`` as one ``AlignedEnv``, so that a joints policy drives
    a learned-kp or pixels video. ``acts_on=None``: ``task_id``'s own observation."""
    task = registry.spec(task_id)
    twin = registry.spec(acts_on) if acts_on is not None else task
    if twin.observation == task.observation:
        env = make(task.id)
        return _rollout(env, env, lambda o: o, lambda o: _clipped(act(o)), steps, seed, picture, every_step, progress)
    if PROVIDERS[twin.observation].needs_frame:
        raise InvalidArgumentError(
            f"a policy that acts on {twin.id} can drive only its own video, not {task.id}'s "
            f"(its observation is made from the frame): render {twin.id}"
        )
    env = AlignedEnv([task.id, twin.id])  # the frame, and any detector, stay the task's own
    own, acting = observation_key(task.observation), observation_key(twin.observation)
    return _rollout(
        env, env.base, lambda o: o[own], lambda o: _clipped(act(o[acting])), steps, seed, picture, every_step, progress
    )


def _clipped(action: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(action, dtype=np.float32).reshape(-1), -1.0, 1.0)


def _rollout(env, shown: KeypointEnv, own: Callable, choose: Callable, steps, seed, picture, every_step, progress):
    """The loop of both rollouts: ``env`` is stepped with ``choose(observation)``; ``picture``
    sees ``shown`` (the task's own env) and ``own(observation)`` (its own observation)."""
    try:
        observation, info = env.reset(seed=seed)
        frames = [picture(shown, own(observation), info)] if every_step else []
        for _ in tqdm(range(steps), desc=f"render {shown.task_spec.id}", unit="step", disable=not progress):
            observation, _, terminated, truncated, info = env.step(choose(observation))
            if every_step:
                frames.append(picture(shown, own(observation), info))
            if terminated or truncated:
                observation, info = env.reset()
        if not every_step:
            frames.append(picture(shown, own(observation), info))
        return Rollout(shown.task_spec.id, frames, env.metadata["render_fps"])
    finally:
        env.close()
