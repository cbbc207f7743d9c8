"""The torch face of a dataset, kept apart so that the numpy path never imports torch."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch.utils.data

from kpbench.datasets.reader import KeypointFrames


class KeypointDataset(torch.utils.data.Dataset):
    """A map-style Dataset of dicts, as ``KeypointFrames`` yields them: ``frame`` (H, W, 3) uint8
    and the per-frame fields (keypoints, state, action...). Safe under a DataLoader with
    ``num_workers > 0``: each worker opens its own HDF5 handle."""

    def __init__(self, frames: KeypointFrames) -> None:
        self.frames = frames

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> dict[str, np.ndarray]:
        return self.frames[index]

    def info(self) -> dict[str, Any]:
        """The file's attributes."""
        return self.frames.info()
