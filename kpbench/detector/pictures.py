"""Pictures of a detector: keypoint overlays (colour = keypoint index, consistent across frames;
size = confidence, as in the study's Figures 1 and 3), reconstructions beside originals, and an
episode video."""

from __future__ import annotations

import numpy as np
import torch

from kpbench import media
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


def episode_video(
    detector: KeypointDetector, task_id: str, out, steps: int = 200, seed: int = 0, scale: int = 3
) -> None:
    """An MP4 of random actions in ``task_id`` with the detector's keypoints drawn on every frame."""
    import kpbench

    env = kpbench.make(task_id)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    frames = [env.render()]
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        frames.append(env.render())
        if terminated or truncated:
            env.reset()
    fps = env.metadata["render_fps"]
    env.close()
    frames = np.stack(frames)
    keypoints, confidence = evaluate.detect(detector, frames)
    pixels = normalized_to_pixels(keypoints, frames.shape[2])
    media.save_mp4(out, [media.overlay_keypoints(f, p, scale, c) for f, p, c in zip(frames, pixels, confidence)], fps)
