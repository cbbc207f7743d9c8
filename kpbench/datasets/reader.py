"""Reading datasets: ``KeypointFrames`` (numpy) and ``KeypointDataset`` (a torch Dataset).

Everything but the frames is small and read once; frames are read lazily, one compressed chunk
per frame, and inflated here (h5py's own fancy indexing reads about 150 frames/s; this reads
several thousand). The HDF5 handle is opened per process, so DataLoader workers are safe.
"""

from __future__ import annotations

import os
import zlib
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from kpbench.datasets import schema
from kpbench.datasets.schema import DatasetError

ITEM_FIELDS = ("keypoints_2d", "keypoints_3d", "camera_matrix", "qpos", "qvel", "actions", "rewards", "episode", "step")


class KeypointFrames:
    """The frames of one split (``"train"``, ``"test"`` or ``"all"``) of a dataset file."""

    def __init__(self, path: str | os.PathLike, split: str = "train") -> None:
        self.path = Path(path)
        if split not in (*schema.SPLITS, "all"):
            raise ValueError(f"split {split!r} is not one of {[*schema.SPLITS, 'all']}")
        self.split = split
        with schema.open_checked(self.path) as file:
            self._info = schema.read_attributes(file)
            rows = np.arange(file["split"].shape[0])
            if split != "all":
                rows = rows[file["split"][()] == schema.SPLITS[split]]
            self.rows = rows
            self._columns = {name: file[name][()][rows] for name in ITEM_FIELDS}
            self._frame_shape = file["frames"].shape[1:]
            self._compressed = file["frames"].compression == "gzip"
        self._file: h5py.File | None = None
        self._pid: int | None = None

    def info(self) -> dict[str, Any]:
        """The file's attributes: task, background, render settings, sources, seed, command..."""
        return dict(self._info)

    def __len__(self) -> int:
        return len(self.rows)

    def _frames(self) -> h5py.Dataset:
        if self._file is None or self._pid != os.getpid():  # a fresh handle in each process
            self._file = schema.open_checked(self.path)
            self._pid = os.getpid()
        return self._file["frames"]

    def frame(self, index: int) -> np.ndarray:
        row = int(self.rows[index])
        frames = self._frames()
        if not self._compressed:
            return frames[row]
        try:
            _, chunk = frames.id.read_direct_chunk((row, 0, 0, 0))
            pixels = bytearray(zlib.decompress(chunk))  # writable, as torch wants its tensors
            return np.frombuffer(pixels, dtype=np.uint8).reshape(self._frame_shape)
        except (zlib.error, OSError, ValueError) as error:
            raise DatasetError(
                f"{self.path}: frame {row} is corrupted ({error}); collect or download it again"
            ) from None

    def __getitem__(self, index: int) -> dict[str, np.ndarray]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} frames")
        index = index % len(self)
        item = {name: self._columns[name][index] for name in ITEM_FIELDS}
        item["frame"] = self.frame(index)
        return item

    def batch(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """Stacked fields of ``indices`` (positions in this split), frames included."""
        indices = np.asarray(indices)
        out = {name: self._columns[name][indices] for name in ITEM_FIELDS}
        out["frame"] = (
            np.stack([self.frame(int(i)) for i in indices])
            if len(indices)
            else np.empty((0, *self._frame_shape), np.uint8)
        )
        return out

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_file"] = state["_pid"] = None
        return state
