"""Frames of a dataset drawn again on another background: every row carries its physics state,
and kpbench owns the renderer, so the robot alone (``black``) can be drawn in exactly the pose of
a textured frame. A training signal no camera gives, used by the cross-background detectors
(their cards say so); it holds no keypoint labels."""

from __future__ import annotations

import dataclasses

import numpy as np
from tqdm import tqdm

from kpbench import registry
from kpbench.datasets.schema import DatasetError
from kpbench.env import make


def on_background(
    info: dict, qpos: np.ndarray, qvel: np.ndarray, background: str = "black", progress: bool = True
) -> np.ndarray:
    """(N, H, W, 3) uint8, H x W the dataset's render size: the states (``qpos``, ``qvel``) of a
    dataset whose attributes are ``info`` (``KeypointFrames.info()``), drawn on ``background`` with
    the dataset's render settings."""
    task = registry.spec(f"{info['domain']}-pixels-{background}")
    if dataclasses.asdict(task.render) != info["render_settings"]:
        raise DatasetError(
            f"{info['task_id']}: rendered with {info['render_settings']}, but {task.id} renders with "
            f"{dataclasses.asdict(task.render)}; collect the dataset again with this kpbench"
        )
    env = make(task.id)
    try:
        env.reset(seed=0)
        frames = np.empty((len(qpos), task.render.height, task.render.width, 3), np.uint8)
        for i in tqdm(range(len(qpos)), desc=f"render on {background}", unit="frame", disable=not progress):
            frames[i] = env.restore(np.concatenate([qpos[i], qvel[i]]))
        return frames
    finally:
        env.close()
