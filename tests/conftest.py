"""Shared test helpers. Tests mirror kpbench's modules; slow whole-episode checks walk every id."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import kpbench
from kpbench import datasets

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


# A small textured dataset, collected once per session, for the dataset and detector tests.
SMALL = datasets.Plan("walker-joints-textured", 240, ("random", "pose"), seed=3, episode_steps=40)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory) -> Path:
    return datasets.collect(SMALL, tmp_path_factory.mktemp("data") / "small.h5", progress=False)


@pytest.fixture
def dataset_copy(small_dataset, tmp_path) -> Path:
    copy = tmp_path / "copy.h5"
    shutil.copyfile(small_dataset, copy)
    return copy
