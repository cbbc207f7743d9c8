"""Reading datasets: ``KeypointFrames`` (numpy) and ``KeypointDataset`` (a torch Dataset).

Everything but the frames is small and read once. Frames are read lazily: the file offset of
every frame's compressed chunk is indexed once, then each frame is one ``pread`` and one
inflate (h5py's fancy indexing reads about 150 frames/s here, its direct chunk reads
about 4,500; this about 10,000). The file descriptor is opened per process, so DataLoader workers
are safe.
"""

from __future__ import annotations

import math
import os
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from kpbench.datasets import chunks, columns, schema
from kpbench.datasets.schema import DatasetError
from kpbench.errors import InvalidArgumentError

# The fields of each item read whole, once; the frames (one deflated chunk a row) are read per
# item, under their own item key.
ITEM_FIELDS = tuple(name for name, field in schema.FIELDS.items() if field.item and field.deflate is None)
FRAME_KEY = schema.FIELDS["frames"].item


class KeypointFrames:
    """The frames of one split (``"train"``, ``"test"`` or ``"all"``) of a dataset file."""

    def __init__(self, path: str | os.PathLike, split: str = "train") -> None:
        self._fd: int | None = None
        self._pid: int | None = None
        self.path = Path(path)
        if split not in (*schema.SPLITS, "all"):
            raise InvalidArgumentError(f"split {split!r} is not one of {[*schema.SPLITS, 'all']}")
        self.split = split
        with schema.open_checked(self.path) as file, schema.reading(self.path):
            self._info = schema.read_attributes(file)
            values = columns.read(file, self.path)  # what the rows mean, checked
            rows = np.arange(len(values["split"]))
            if split != "all":
                rows = rows[values["split"] == schema.SPLITS[split]]
            self.rows = rows
            self._columns = {name: values[name][rows] for name in ITEM_FIELDS}
            self._frame_shape = file["frames"].shape[1:]  # the file's own frame size
            self._frame_bytes = math.prod(self._frame_shape)
            self._offsets, self._sizes = chunks.frame_index(file["frames"], self.path)

    def info(self) -> dict[str, Any]:
        """The file's attributes: task, background, render settings, sources, seed, command..."""
        return dict(self._info)

    def __len__(self) -> int:
        return len(self.rows)

    def _descriptor(self) -> int:
        if self._fd is None or self._pid != os.getpid():  # a fresh descriptor in each process
            self._fd = os.open(self.path, os.O_RDONLY)
            self._pid = os.getpid()
        return self._fd

    def frame(self, index: int) -> np.ndarray:
        """Frame ``index`` of the split, (H, W, 3) uint8, decompressed from its chunk."""
        row = int(self.rows[index])
        try:
            chunk = os.pread(self._descriptor(), int(self._sizes[row]), int(self._offsets[row]))
            pixels = bytearray(chunks.inflate(chunk, self._frame_bytes))  # writable, for torch
            return np.frombuffer(pixels, dtype=np.uint8).reshape(self._frame_shape)
        except (zlib.error, OSError, ValueError) as error:
            raise DatasetError(f"{self.path}: frame {row} is corrupted ({error}); {schema.FIX}") from None

    def __getitem__(self, index: int) -> dict[str, np.ndarray]:
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} frames")
        index = index % len(self)
        item = {name: self._columns[name][index] for name in ITEM_FIELDS}
        item[FRAME_KEY] = self.frame(index)
        return item

    def batch(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """Stacked fields of ``indices`` (positions in this split), frames included."""
        indices = np.asarray(indices)
        out = {name: self._columns[name][indices] for name in ITEM_FIELDS}
        out[FRAME_KEY] = (
            np.stack([self.frame(int(i)) for i in indices])
            if len(indices)
            else np.empty((0, *self._frame_shape), np.uint8)
        )
        return out

    def close(self) -> None:
        """Closes the file descriptor (in the process that opened it)."""
        if self._fd is not None and self._pid == os.getpid():
            os.close(self._fd)
        self._fd = None

    def __del__(self) -> None:
        self.close()

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_fd"] = state["_pid"] = None
        return state
