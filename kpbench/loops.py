"""Timed step loops over kpbench envs, for the benchmarks (``kpbench.timing.rates`` runs them)."""

from __future__ import annotations

import numpy as np
from gymnasium.vector import VectorEnv

from kpbench import timing
from kpbench.env import KeypointEnv, make
from kpbench.vector import make_vec

ACTIONS = 1000  # random actions per loop, cycled


def random_actions(shape: tuple[int, ...], num: int = ACTIONS) -> np.ndarray:
    """``num`` seeded uniform actions in [-1, 1] of ``shape`` each, float32."""
    return np.random.default_rng(0).uniform(-1, 1, (num, *shape)).astype(np.float32)


def single_loop(task_id: str) -> tuple[KeypointEnv, timing.Loop]:
    """A fresh env of ``task_id`` and a ``timing.rates`` loop stepping it with random actions."""
    env = make(task_id)
    env.reset(seed=0)
    actions = random_actions(env.action_space.shape)

    def step(i: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[i % ACTIONS])
        if terminated or truncated:
            env.reset()

    return env, (step, 1)


def async_loop(task_id: str, num_envs: int = 2) -> tuple[VectorEnv, timing.Loop]:
    """A fresh async vector env of ``num_envs`` envs and a ``timing.rates`` loop stepping it."""
    envs = make_vec(task_id, num_envs, "async")
    envs.reset(seed=0)
    actions = random_actions(envs.action_space.shape)
    return envs, (lambda i: envs.step(actions[i % ACTIONS]), num_envs)
