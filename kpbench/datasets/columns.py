"""What the columns of a dataset file mean, checked row by row.

``schema.check`` (layout, dtypes, sizes, storage), the state digest and each frame's checksum
catch damage; they do not catch a file whose columns were crafted consistently: a source index
past the ``sources`` table, a texture name that is not text, episodes that are not runs of
steps 0, 1, ..., NaN in a state, an episode id of 2x10^9 that a later ``bincount`` would turn
into gigabytes. ``read`` reads every column but the frames and checks each against what the file
says it holds; ``verify``, the frames reader, the episodes loader and ``publish`` all read through
it, so a file that verifies reads, and one that does not fails in one DatasetError naming the
file, the field and its first bad row. Every check is vectorized and allocates no more than the
columns themselves, which ``schema.check`` has bounded by the file's size.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from kpbench.datasets import schema
from kpbench.datasets.schema import FIX, DatasetError
from kpbench.lazy import lazy_module

h5py = lazy_module("h5py")  # executed on first use: importing this module stays cheap

FLOAT_FIELDS = tuple(name for name in schema.STATE_FIELDS if np.dtype(schema.FIELDS[name].dtype).kind == "f")
# What a file's plan attribute must name: the fields of collection.Plan (publish reads them).
PLAN_KEYS = ("task_id", "frames", "sources", "seed", "episode_steps", "shards")
# The columns that hold one value per episode: ``split`` (whole episodes to one side), ``source``
# (an episode comes from one source) and ``texture`` (drawn when an episode starts).
PER_EPISODE = ("split", "source", "texture")


def _fail(path: str | Path, field: str, row: int, problem: str) -> DatasetError:
    return DatasetError(f"{path}: field {field} row {row} {problem}; {FIX}")


def _show(value: Any) -> str:
    """A column's value as Python writes it: ``b'train-001'``, ``3``."""
    return repr(value.item() if isinstance(value, np.generic) else value)


def _first(bad: np.ndarray) -> int | None:
    rows = np.flatnonzero(bad)
    return int(rows[0]) if len(rows) else None


def read(file: h5py.File, path: str | Path, digest: bool = False) -> dict[str, np.ndarray]:
    """Every column but the frames of an open file that passed ``schema.check``, checked
    (``check``); returns them by field name. With ``digest``, first recomputes the state digest,
    which catches damage outside the frames (whose deflate streams carry their own checksums)."""
    with schema.reading(path):
        arrays = {name: file[name][()] for name in schema.STATE_FIELDS}
        info = schema.read_attributes(file)
        keypoints = file["keypoints_2d"].shape[1]
    if digest and schema.state_digest(arrays) != info["state_sha256"]:
        raise DatasetError(f"{path}: state digest mismatch: the file is corrupted; {FIX}")
    check(arrays, info, keypoints, path)
    return arrays


def check(arrays: dict[str, np.ndarray], info: dict[str, Any], keypoints: int, path: str | Path) -> None:
    """Checks the columns ``arrays`` (every state field) against the attributes ``info`` of a
    file with ``keypoints`` keypoints; returns nothing, raises DatasetError on the first problem."""
    _check_finite(arrays, path)
    starts = _check_episodes(arrays, info, path)
    _check_steps(arrays["step"], starts, path)
    _check_per_episode(arrays, starts, path)
    _check_split(arrays, info, path)
    _check_sources(arrays["source"], info, path)
    _check_textures(arrays["texture"], path)
    _check_attributes(info, keypoints, path)


def _check_finite(arrays: dict[str, np.ndarray], path: str | Path) -> None:
    for name in FLOAT_FIELDS:
        values = arrays[name]
        row = _first(~np.isfinite(values.reshape(len(values), -1)).all(axis=1))
        if row is not None:
            bad = next(v for v in np.ravel(values[row]) if not np.isfinite(v))
            raise _fail(path, name, row, f"holds {bad}, not a finite number")


def _check_episodes(arrays: dict[str, np.ndarray], info: dict[str, Any], path: str | Path) -> np.ndarray:
    """The first row of each episode; DatasetError unless the episodes are numbered 0, 1, ... in
    file order, each one run of rows, as many as the ``episodes`` attribute says."""
    episode = arrays["episode"].astype(np.int64)
    if not len(episode):
        raise DatasetError(f"{path}: the file holds no frames; {FIX}")
    expected = np.r_[0, episode[:-1] + 1]  # each row: the previous one's episode, or the next
    row = _first((episode != expected) & (episode != np.r_[0, episode[:-1]]))
    if row is not None:
        after = "" if row == 0 else f" after {episode[row - 1]}"
        raise _fail(
            path,
            "episode",
            row,
            f"is {episode[row]}{after}: episodes are numbered 0, 1, ... in file order, each one run of rows",
        )
    count = int(episode[-1]) + 1
    if info.get("episodes") != count:
        raise DatasetError(f"{path}: attribute episodes is {info.get('episodes')!r}, the rows hold {count}; {FIX}")
    return np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])


def _episode_of_rows(starts: np.ndarray, rows: int) -> np.ndarray:
    """For each row, the index of its episode's first row."""
    return np.repeat(starts, np.diff(np.r_[starts, rows]))


def _check_steps(step: np.ndarray, starts: np.ndarray, path: str | Path) -> None:
    expected = np.arange(len(step)) - _episode_of_rows(starts, len(step))
    row = _first(step != expected)
    if row is not None:
        problem = f"is {step[row]}, not {expected[row]}: steps count 0, 1, ... within each episode"
        raise _fail(path, "step", row, problem)


def _check_per_episode(arrays: dict[str, np.ndarray], starts: np.ndarray, path: str | Path) -> None:
    first_rows = _episode_of_rows(starts, len(arrays["episode"]))
    for name in PER_EPISODE:
        values = arrays[name]
        row = _first(values != values[first_rows])
        if row is not None:
            raise _fail(
                path,
                name,
                row,
                f"is {_show(values[row])}, but its episode began with {_show(values[first_rows[row]])}: "
                "it holds one value per episode",
            )


def _check_split(arrays: dict[str, np.ndarray], info: dict[str, Any], path: str | Path) -> None:
    split, episode = arrays["split"], arrays["episode"]
    row = _first(split > max(schema.SPLITS.values()))
    if row is not None:
        raise _fail(path, "split", row, f"is {split[row]}, not 0 (train) or 1 (test)")
    test = np.asarray(info.get("test_episodes"))
    count = int(episode[-1]) + 1
    if (
        test.ndim != 1
        or (len(test) and test.dtype.kind not in "iu")
        or np.any(np.diff(test) <= 0)
        or (len(test) and (test[0] < 0 or test[-1] >= count))
    ):
        raise DatasetError(
            f"{path}: attribute test_episodes is not an increasing list of episode ids below {count}; {FIX}"
        )
    listed = np.zeros(count, np.uint8)  # count <= rows: bounded by the file
    listed[test.astype(np.int64)] = 1
    row = _first(split != listed[episode])
    if row is not None:
        says = "lists" if listed[episode[row]] else "does not list"
        raise _fail(path, "split", row, f"is {split[row]}, but attribute test_episodes {says} episode {episode[row]}")


def _check_sources(source: np.ndarray, info: dict[str, Any], path: str | Path) -> None:
    sources = info.get("sources")
    if not isinstance(sources, list) or not all(isinstance(s, str) for s in sources):
        raise DatasetError(f"{path}: attribute sources is not a list of names; {FIX}")
    row = _first(source >= len(sources))
    if row is not None:
        raise _fail(path, "source", row, f"is {source[row]}, but attribute sources lists {len(sources)}")


def _check_textures(texture: np.ndarray, path: str | Path) -> None:
    for value in np.unique(texture):
        try:
            value.decode("utf-8")
        except UnicodeDecodeError:
            row = _first(texture == value)
            raise _fail(path, "texture", row, f"is {_show(value)}, not UTF-8 text") from None


def _check_attributes(info: dict[str, Any], keypoints: int, path: str | Path) -> None:
    names = info.get("keypoint_names")
    if not isinstance(names, list) or len(names) != keypoints:
        raise DatasetError(f"{path}: attribute keypoint_names does not name the fields' {keypoints} keypoints; {FIX}")
    plan = info.get("plan")
    missing = [key for key in PLAN_KEYS if not isinstance(plan, dict) or key not in plan]
    if missing:
        raise DatasetError(f"{path}: attribute plan lacks {missing}: it cannot say how the file was collected; {FIX}")
    if plan["frames"] != info.get("frames") or list(plan["sources"]) != info["sources"]:
        raise DatasetError(f"{path}: attribute plan describes other frames or sources than the file holds; {FIX}")
