"""Shared test helpers. Tests mirror kpbench's modules; slow whole-episode checks walk every id."""

from __future__ import annotations

import numpy as np
import pytest

import kpbench

ALL_IDS = kpbench.list_tasks()


def random_actions(steps: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (steps, 6)).astype(np.float32)


@pytest.fixture
def make_env():
    """Makes envs and closes them after the test."""
    envs = []

    def factory(task_id: str, **kwargs):
        env = kpbench.make(task_id, **kwargs)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()
