"""Pictures of a detector: keypoint overlays (colour = keypoint index, consistent across frames;
size = confidence, as in the study's Figures 1 and 3), reconstructions beside originals, and the
frames of an episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from kpbench import media, rollout
from kpbench.camera import normalized_to_pixels
from kpbench.detector import evaluate
from kpbench.observations.network import KeypointDetector


def overlay_grid(detector: KeypointDetector, frames: np.ndarray, columns: int = 4) -> np.ndarray:
    """Frames with their learned keypoints (colour = index, size = confidence)."""
    keypoints, confidence = evaluate.detect(detector, frames)
    pixels = normalized_to_pixels(keypoints, frames.shape[2])
    return media.grid([media.overlay_keypoints(f, p, 2, c) for f, p, c in zip(frames, pixels, confidence)], columns)


@torch.no_grad()
def reconstruction_grid(detector: KeypointDetector, frames: np.ndarray) -> np.ndarray:
    """Each frame beside its reconstruction (appearance from the frame itself if conditional)."""
    detector.eval()
    batch = torch.from_numpy(frames)
    images = detector.reconstruct(batch, batch if detector.config.conditional else None).clamp(0, 1)
    images = torch.nn.functional.interpolate(images, size=frames.shape[1:3], mode="nearest")
    images = (images.permute(0, 2, 3, 1).numpy() * 255).round().astype(np.uint8)
    pairs = [tile for pair in zip(frames, images) for tile in pair]
    return media.grid(pairs, 4)


def episode_frames(
    detector: KeypointDetector, task_id: str, steps: int = 200, seed: int = 0, scale: int = 3
) -> rollout.Rollout:
    """Random actions in ``task_id`` (``kpbench.rollout.random_rollout``), with the detector's
    keypoints drawn on each of the ``steps + 1`` frames."""
    episode = rollout.random_rollout(task_id, steps, seed)
    frames = np.stack(episode.frames)
    keypoints, confidence = evaluate.detect(detector, frames)
    pixels = normalized_to_pixels(keypoints, frames.shape[2])
    drawn = [media.overlay_keypoints(f, p, scale, c) for f, p, c in zip(frames, pixels, confidence)]
    return dataclasses.replace(episode, frames=drawn)
