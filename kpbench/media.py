"""Pictures people look at: keypoint overlays, PNG frames and MP4 videos."""

from __future__ import annotations

import os
from collections.abc import Sequence

import cv2
import numpy as np

from kpbench.errors import WriteError
from kpbench.fileio import atomic_path

# Distinct colours (RGB), indexed by keypoint so that a keypoint keeps its colour in every frame.
PALETTE = np.array(
    [
        (230, 25, 75),
        (60, 180, 75),
        (255, 225, 25),
        (0, 130, 200),
        (245, 130, 48),
        (145, 30, 180),
        (70, 240, 240),
        (240, 50, 230),
        (210, 245, 60),
        (250, 190, 212),
        (0, 128, 128),
        (220, 190, 255),
        (170, 110, 40),
        (255, 250, 200),
        (128, 0, 0),
        (170, 255, 195),
    ],
    dtype=np.uint8,
)


def upscale(frame: np.ndarray, scale: int) -> np.ndarray:
    """``frame`` enlarged ``scale`` times with nearest-neighbour pixels (itself when ``scale`` <= 1)."""
    return cv2.resize(frame, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST) if scale > 1 else frame


def overlay_keypoints(
    frame: np.ndarray, keypoints_2d: np.ndarray, scale: int = 4, confidence: np.ndarray | None = None
) -> np.ndarray:
    """The frame upscaled by ``scale`` with keypoint k drawn as a disc of colour k; its radius
    grows with ``confidence`` (in [0, 1]) when given."""
    image = np.ascontiguousarray(upscale(frame, scale))
    for k, (x, y) in enumerate(np.asarray(keypoints_2d, dtype=np.float64)):
        if not np.isfinite([x, y]).all():
            continue
        radius = max(2, round(scale * (1.0 + 2.0 * (1.0 if confidence is None else float(confidence[k])))))
        centre = (round((x + 0.5) * scale - 0.5), round((y + 0.5) * scale - 0.5))
        colour = tuple(int(c) for c in PALETTE[k % len(PALETTE)])
        cv2.circle(image, centre, radius, colour, thickness=-1, lineType=cv2.LINE_AA)
        cv2.circle(image, centre, radius, (255, 255, 255), thickness=1, lineType=cv2.LINE_AA)
    return image


def grid(images: Sequence[np.ndarray], columns: int) -> np.ndarray:
    """Tiles equally sized images row by row, padding the last row with black."""
    height, width = images[0].shape[:2]
    rows = -(-len(images) // columns)
    canvas = np.zeros((rows * height, columns * width, 3), dtype=np.uint8)
    for i, image in enumerate(images):
        r, c = divmod(i, columns)
        canvas[r * height : (r + 1) * height, c * width : (c + 1) * width] = image
    return canvas


def save_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Writes an RGB ``image`` as a PNG, whole or not at all."""
    with atomic_path(path) as temporary:
        if not cv2.imwrite(str(temporary), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
            raise WriteError(f"could not write PNG {path}")


def save_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: int) -> None:
    """Writes RGB ``frames`` as an MP4 at ``fps``, whole or not at all."""
    height, width = frames[0].shape[:2]
    with atomic_path(path) as temporary:
        writer = cv2.VideoWriter(str(temporary), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
        if not writer.isOpened():
            raise WriteError(f"OpenCV could not open an MP4 writer for {path}")
        for frame in frames:
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        writer.release()
