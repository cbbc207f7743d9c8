"""The episode loop: one whole episode per env of a vector env, deterministic actions clipped to
the action space, each episode's return. ``measure`` builds the vector env for a task and a list
of seeds and runs an ``OnnxPolicy`` on it; ``evaluate_onnx`` makes ``kpbench evaluate``'s report."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from kpbench import software
from kpbench.evaluation.policy import OnnxPolicy, read_model
from kpbench.fileio import portable_path
from kpbench.spec import TaskSpec
from kpbench.vector import make_vec

Policy = Callable[[np.ndarray], np.ndarray]


def run_episodes(envs, policy: Policy, seeds: int | Sequence[int]) -> np.ndarray:
    """One episode in each env of a vector env under ``policy`` (observations (B, D) -> actions
    (B, A), clipped to [-1, 1]); their returns. ``seeds``: one per env (episode i reset with
    ``seeds[i]``), or an int s for s, s + 1, ... as Gymnasium's ``reset(seed=s)``."""
    observations, _ = envs.reset(seed=seeds if isinstance(seeds, int) else [int(s) for s in seeds])
    returns, running = np.zeros(envs.num_envs), np.ones(envs.num_envs, dtype=bool)
    while running.any():
        actions = np.clip(np.asarray(policy(observations), dtype=np.float32), -1.0, 1.0)
        observations, rewards, terminated, truncated, _ = envs.step(actions)
        returns += np.where(running, rewards, 0.0)
        running &= ~(terminated | truncated)
    return returns


def summary(returns: np.ndarray) -> dict[str, Any]:
    """The returns (rounded), their mean and their standard deviation, for JSON."""
    return {
        "returns": [round(float(r), 3) for r in returns],
        "mean": float(np.mean(returns)),
        "std": float(np.std(returns)),
    }


def measure(
    task_id: str, policy: OnnxPolicy, seeds: Sequence[int], vectorization: str = "sync", **options: Any
) -> tuple[np.ndarray, TaskSpec]:
    """The returns of ``policy`` on ``task_id``, one episode per seed in order, and the task's
    spec (with ``options``, the ``kpbench.make`` keywords such as ``include_confidence``).
    Refuses a policy whose input does not fit the task's observations."""
    envs = make_vec(task_id, len(seeds), vectorization, **options)
    try:
        task = envs.call("task_spec")[0]  # with the options, as the run's result records it
        policy.check_task(task.id, int(np.prod(envs.single_observation_space.shape)))
        return run_episodes(envs, policy, seeds), task
    finally:
        envs.close()


def evaluate_onnx(
    task_id: str,
    policy_path: str | os.PathLike,
    episodes: int = 10,
    seed: int = 0,
    vectorization: str = "sync",
    **options: Any,
) -> dict[str, Any]:
    """Runs an ONNX policy (``kpbench train``'s ``policy.onnx``) for ``episodes`` episodes seeded
    ``seed``, ``seed + 1``, ...; a report for JSON. ``options``: ``kpbench.make`` keywords
    (``include_confidence``) the policy was trained with."""
    model = read_model(policy_path)
    policy = OnnxPolicy(model, name=str(policy_path))
    returns, task = measure(task_id, policy, range(seed, seed + episodes), vectorization, **options)
    return {
        "task": task.describe(),
        "policy": portable_path(policy_path),
        "policy_sha256": hashlib.sha256(model).hexdigest(),
        "trained_on": policy.trained_on,
        "seed": seed,
        "episodes": episodes,
        **summary(returns),
        "software": software.versions(),
    }
