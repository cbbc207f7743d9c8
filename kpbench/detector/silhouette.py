"""Silhouette priors for detector training: where the body is, without keypoint labels.

On kpbench's black background the robot is every pixel that is not black (the floor and sky are
black too), so a frame's own pixels give the body's silhouette; a textured frame's silhouette
comes from the black re-render of its physics state (``kpbench.datasets.rerender``), the same
privileged signal cross-background reconstruction uses. Two priors read it:

- ``coverage_loss``: over the body's pixels, the squared distance beyond a radius to the
  nearest keypoint. Reconstruction alone may leave a limb without a keypoint when the decoder
  can draw it from other keypoints' positions (the v2 walker's right leg, the v2 cheetah's toes);
  this term makes every part of the body lie near some keypoint.
- ``off_body_loss``: per keypoint, the squared distance beyond a small margin to the nearest body
  pixel, so that no keypoint floats beside the body, moving rigidly with it.

Both work on a coarse grid (``GRID`` cells a side, the heatmaps' resolution): a limb is still a
cell or two wide there, and the distances cost B x cells x K, nothing beside the network.
"""

from __future__ import annotations

import torch

GRID = 32  # cells a side of the silhouette grid
# A cell is body where its brightest channel (averaged over the cell) exceeds this: the black
# background renders as exact zeros, and a limb's anti-aliased edge still counts.
THRESHOLD = 0.04


def silhouettes(frames: torch.Tensor, size: int = GRID) -> torch.Tensor:
    """Black-background frames (uint8 (B, H, W, 3) or float (B, 3, H, W) in [0, 1]) -> (B, size *
    size) float masks, 1 where the cell shows the body."""
    if frames.dtype == torch.uint8:
        frames = frames.permute(0, 3, 1, 2).float() / 255
    cells = torch.nn.functional.adaptive_avg_pool2d(frames, size).amax(dim=1)
    return (cells > THRESHOLD).flatten(1).to(frames.dtype)


def _cell_centres(size: int, dtype: torch.dtype) -> torch.Tensor:
    """(size * size, 2) (x, y) centres of the grid's cells in [-1, 1] image units, row-major."""
    step = 2 / size
    centres = torch.linspace(-1 + step / 2, 1 - step / 2, size, dtype=dtype)
    ys, xs = torch.meshgrid(centres, centres, indexing="ij")
    return torch.stack([xs.flatten(), ys.flatten()], dim=-1)


def _distances(keypoints: torch.Tensor, size: int) -> torch.Tensor:
    """(B, K, 2) keypoints -> (B, cells, K) distances from each cell centre to each keypoint."""
    centres = _cell_centres(size, keypoints.dtype)
    return torch.linalg.vector_norm(centres[None, :, None, :] - keypoints[:, None, :, :], dim=-1)


def coverage_loss(keypoints: torch.Tensor, masks: torch.Tensor, radius: float) -> torch.Tensor:
    """(B, K, 2) keypoints and (B, cells) silhouette masks -> (B,) mean over body cells of
    max(0, d - radius)^2, d the distance to the nearest keypoint (0 for a frame with no body)."""
    size = round(masks.shape[1] ** 0.5)
    nearest = _distances(keypoints, size).amin(dim=-1)
    uncovered = torch.relu(nearest - radius) ** 2
    return (uncovered * masks).sum(dim=1) / masks.sum(dim=1).clamp(min=1)


def off_body_loss(keypoints: torch.Tensor, masks: torch.Tensor, margin: float) -> torch.Tensor:
    """(B, K, 2) keypoints and (B, cells) silhouette masks -> (B,) mean over keypoints of
    max(0, d - margin)^2, d the distance to the nearest body cell (0 for a frame with no body)."""
    size = round(masks.shape[1] ** 0.5)
    distances = _distances(keypoints, size)
    far = 10.0  # beyond any distance in the image (at most 2 sqrt 2), and finite: no NaN gradients
    nearest = torch.where(masks[:, :, None] > 0, distances, far).amin(dim=1)
    has_body = masks.sum(dim=1) > 0
    loss = (torch.relu(nearest - margin) ** 2).mean(dim=1)
    return torch.where(has_body, loss, torch.zeros_like(loss))
