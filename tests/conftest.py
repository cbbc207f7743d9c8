"""Shared test helpers. Tests mirror kpbench's modules. The default tier builds and steps every
id; whole episodes run there on ``EPISODE_IDS`` only, and on every id in the slow tier."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import kpbench
from kpbench import datasets

ALL_IDS = kpbench.list_tasks()
# One id per observation, both domains, every background, the cheaper domain where a frame is
# rendered and detected: a whole episode on these proves each part once; the slow tier walks all 32.
EPISODE_IDS = (
    "cheetah-learned-kp-v3",
    "walker-pixels-default-v0",
    "walker-true-kp-textured-v0",
    "cheetah-joints-textured-heldout-v0",
)


def thinned(ids, keep=EPISODE_IDS) -> list:
    """``ids`` as parameters, those outside ``keep`` marked ``slow``."""
    return [task_id if task_id in keep else pytest.param(task_id, marks=pytest.mark.slow) for task_id in ids]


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
