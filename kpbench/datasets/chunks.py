"""The frames' compressed chunks: where each lies in the file, inflating one, and checking them all.

Frames are stored one deflated (zlib) chunk a frame, so every frame carries its own adler32
checksum: ``verify_frames`` inflates them all to find the first damaged one, without h5py, in
runs of neighbouring chunks that each take one ``pread``.
"""

from __future__ import annotations

import math
import os
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from kpbench.datasets import schema
from kpbench.datasets.schema import DatasetError
from kpbench.lazy import lazy_module

h5py = lazy_module("h5py")  # executed on first use: importing this module stays cheap

RUN_CHUNKS = 256  # chunks per read when checking
RUN_BYTES = 8 << 20  # and at most this many bytes per read
RUN_GAP = 64 << 10  # a gap wider than this between two chunks starts another read
# zlib releases the GIL while it inflates, so threads check runs side by side.
THREADS = min(4, os.cpu_count() or 1)


def frame_index(frames: h5py.Dataset, path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """The file offset and the size of each frame's chunk, as two int64 arrays over the frames.
    DatasetError where the frames are not one deflated frame per chunk, or a chunk is missing,
    stored unfiltered or past the end of the file. The caller has run ``schema.check``, which
    bounds the number of frames by the chunks the file holds."""
    if frames.compression != "gzip" or frames.chunks != (1, *frames.shape[1:]):
        raise DatasetError(f"{path}: frames are not stored one deflated frame per chunk; {schema.FIX}")
    offsets = np.full(frames.shape[0], -1, np.int64)
    sizes = np.zeros(frames.shape[0], np.int64)
    unfiltered = []

    def index(chunk: h5py.h5d.StoreInfo) -> None:
        row = chunk.chunk_offset[0]
        offsets[row], sizes[row] = chunk.byte_offset, chunk.size
        if chunk.filter_mask:
            unfiltered.append(row)

    with schema.reading(path):
        frames.id.chunk_iter(index)
        end = frames.file.id.get_filesize()
    problems = [
        ("was never written", np.flatnonzero(offsets < 0)),
        ("is stored without its deflate filter", np.array(unfiltered, np.int64)),
        ("lies past the end of the file", np.flatnonzero(offsets + sizes > end)),
    ]
    for problem, rows in problems:
        if len(rows):
            raise DatasetError(f"{path}: frame {int(rows.min())} {problem}; {schema.FIX}")
    return offsets, sizes


def inflate(chunk: bytes | memoryview, size: int) -> bytes:
    """The ``size`` bytes that deflated ``chunk`` holds, its checksum checked; zlib.error where
    the stream is damaged or holds another number of bytes (read no further than one byte past
    ``size``, so that a crafted chunk cannot inflate to gigabytes)."""
    stream = zlib.decompressobj()
    data = stream.decompress(chunk, size + 1)
    if len(data) != size or not stream.eof:
        raise zlib.error(f"holds {'more than ' if len(data) > size else ''}{len(data)} bytes, not {size}")
    return data


def _runs(offsets: np.ndarray, sizes: np.ndarray) -> list[list[int]]:
    """The rows in file order, cut into runs of neighbouring chunks, each to be read at once."""
    runs: list[list[int]] = []
    first = end = 0
    for row in np.argsort(offsets, kind="stable").tolist():
        offset, size = int(offsets[row]), int(sizes[row])
        run = runs[-1] if runs else []
        if not run or len(run) == RUN_CHUNKS or offset - end > RUN_GAP or offset + size - first > RUN_BYTES:
            runs.append(run := [])
            first = offset
        run.append(row)
        end = max(end, offset + size)
    return runs


def verify_frames(path: str | os.PathLike) -> int:
    """Inflates every frame of the dataset at ``path`` and checks its checksum and size; returns
    the number of frames. Raises DatasetError naming the first damaged frame and how many are."""
    path = Path(path)
    with schema.open_checked(path) as file:
        frames = file["frames"]
        offsets, sizes = frame_index(frames, path)
        frame_bytes = math.prod(frames.shape[1:]) * frames.dtype.itemsize
    descriptor = os.open(path, os.O_RDONLY)

    def check(run: list[int]) -> list[tuple[int, str]]:
        start, end = int(offsets[run[0]]), int((offsets[run] + sizes[run]).max())
        block = memoryview(os.pread(descriptor, end - start, start))
        bad = []
        for row in run:
            begin = int(offsets[row]) - start
            try:
                inflate(block[begin : begin + int(sizes[row])], frame_bytes)
            except zlib.error as error:
                bad.append((row, str(error)))
        return bad

    try:
        with ThreadPoolExecutor(THREADS) as pool:
            bad = sorted(problem for run in pool.map(check, _runs(offsets, sizes)) for problem in run)
    except OSError as error:
        raise DatasetError(f"{path}: unreadable frames ({error}); {schema.FIX}") from None
    finally:
        os.close(descriptor)
    if bad:
        (row, reason), more = bad[0], f", and {len(bad) - 1} more frames are" if len(bad) > 1 else ""
        raise DatasetError(f"{path}: frame {row} is corrupted ({reason}){more}; {schema.FIX}")
    return len(offsets)
