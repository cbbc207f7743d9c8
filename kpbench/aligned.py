"""Several observations of one physics state, step by step: joints, true keypoints, learned
keypoints and pixels of the same robot, as one Gymnasium env with a Dict observation.

>>> env = kpbench.make_aligned("walker")                     # all four, on black
>>> observation, info = env.reset(seed=0)
>>> sorted(observation)
['joints', 'learned_kp', 'pixels', 'true_kp']

Its members are ordinary kpbench tasks of one domain and background (``task_ids``, versioned),
so a result on one key is a result on that task. The frame is rendered once a step and every
provider reads the same ``StepView``. Offline datasets (``kpbench data export``) record these ids,
so ``recover_environment()`` gives back exactly the env that made them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from kpbench import registry
from kpbench.env import KeypointEnv
from kpbench.errors import InvalidArgumentError
from kpbench.observations import PROVIDERS, StepView
from kpbench.spec import TaskSpec

# Every observation of a domain, by its one name in datasets, exports and Dict keys (an identifier;
# its tasks spell it with a hyphen, walker-true-kp, and member_ids takes either spelling).
OBSERVATIONS = ("joints", "true_kp", "learned_kp", "pixels")
ENTRY_POINT = "kpbench.aligned:AlignedEnv"


def observation_key(observation: str) -> str:
    """The Dict key of an observation: ``true-kp`` -> ``true_kp`` (keys are identifiers)."""
    return observation.replace("-", "_")


def member_ids(domain: str, background: str = "black", observations: Sequence[str] = OBSERVATIONS) -> list[str]:
    """The canonical (newest, versioned) task ids of ``observations`` on ``domain`` and ``background``."""
    if isinstance(observations, str) or not observations:
        raise InvalidArgumentError(f"observations must be a non-empty list of {list(OBSERVATIONS)}")
    names = [observation.replace("_", "-") for observation in observations]
    unknown = [name for name in names if name not in PROVIDERS]
    if unknown:
        raise InvalidArgumentError(
            f"unknown observation(s) {unknown}; choose from {sorted(map(observation_key, PROVIDERS))}"
        )
    suffix = "" if background == "black" else f"-{background}"
    return [registry.spec(f"{domain}-{name}{suffix}").id for name in names]


class AlignedEnv(gym.Env):
    """The tasks ``task_ids`` (one domain and background, distinct observations) stepped as one:
    the observation is a Dict keyed by ``observation_key``; reward, termination and ``info`` are
    the tasks' own (they share them)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, task_ids: Sequence[str], render_mode: str | None = "rgb_array") -> None:
        specs = _member_specs(task_ids)
        # The frame is rendered once a step, by a member that reads it (if any does).
        base = next((s for s in specs if PROVIDERS[s.observation].needs_frame), specs[0])
        self.base = KeypointEnv(base, render_mode=render_mode)
        self.task_ids = [spec.id for spec in specs]
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.base.metadata["render_fps"]}
        self.providers = {
            observation_key(spec.observation): (
                self.base._provider if spec is base else PROVIDERS[spec.observation](self.base.robot, spec)
            )
            for spec in specs
        }
        # the base env skips the keypoint projection when its own provider never reads it
        # (joints); here another member may
        self.base._reads_keypoints = any(p.reads_keypoints for p in self.providers.values())
        self.observation_space = spaces.Dict({key: p.space for key, p in self.providers.items()})
        self.action_space = self.base.action_space
        self.spec = env_spec(self.task_ids)

    @property
    def robot(self):
        """The ``Robot`` that every member observes."""
        return self.base.robot

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        view, info = self.base.reset_view(seed=seed, options=options)
        return self.observe(view), info

    def step(self, action):
        view, reward, terminated, truncated, info = self.base.step_view(action)
        return self.observe(view), reward, terminated, truncated, info

    def observe(self, view: StepView) -> dict[str, np.ndarray]:
        """Every member's observation of one ``StepView``."""
        return {key: provider.observe(view) for key, provider in self.providers.items()}

    def observe_batch(self, views: Sequence[StepView]) -> dict[str, np.ndarray]:
        """Every member's observations of many views, each in one batched call (one detector run)."""
        return {key: provider.observe_batch(views) for key, provider in self.providers.items()}

    def render(self) -> np.ndarray | None:
        return self.base.render()

    def close(self) -> None:
        self.base.close()


def _member_specs(task_ids: Sequence[str]) -> list[TaskSpec]:
    if isinstance(task_ids, str) or not task_ids:
        raise InvalidArgumentError("task_ids must be a non-empty list of kpbench task ids, e.g. ['walker-joints']")
    specs = [registry.spec(task_id) for task_id in task_ids]
    first = specs[0]
    for spec in specs[1:]:
        if (spec.domain, spec.background, spec.render) != (first.domain, first.background, first.render):
            raise InvalidArgumentError(
                f"{spec.id} and {first.id} differ in domain, background or render settings: "
                "aligned tasks observe one robot in one scene"
            )
    keys = [observation_key(spec.observation) for spec in specs]
    if len(set(keys)) != len(keys):
        raise InvalidArgumentError(f"each observation may appear once, got {[s.id for s in specs]}")
    return specs


def env_spec(task_ids: Sequence[str]) -> EnvSpec:
    """A Gymnasium ``EnvSpec`` that ``gymnasium.make`` turns into ``AlignedEnv(task_ids)``; the
    ids are versioned, so the spec names the exact tasks."""
    specs = _member_specs(task_ids)
    first = specs[0]
    background = "" if first.background == "black" else f"-{first.background}"
    return EnvSpec(
        id=f"kpbench/{first.domain}-aligned{background}-v0",
        entry_point=ENTRY_POINT,
        max_episode_steps=first.episode_steps,
        kwargs={"task_ids": [spec.id for spec in specs]},
    )


def make_aligned(domain: str, background: str = "black", observations: Sequence[str] = OBSERVATIONS) -> AlignedEnv:
    """The aligned env of ``observations`` (default all four) on ``domain`` and ``background``."""
    return AlignedEnv(member_ids(domain, background, observations))
