"""The HDF5 layout of a kpbench keypoint dataset (schema version 1), and its checks.

One row per frame, all datasets flat over frames (N):

    frames         (N, 128, 128, 3) uint8   one frame per chunk, deflate (zlib) level 1
    keypoints_2d   (N, K, 2) float32        pixel (x, y) of the true keypoints in the frame
    keypoints_3d   (N, K, 3) float32        the same points in the camera frame
    camera_matrix  (N, 3, 4) float32        pixel = (u / s, v / s) of matrix @ [x, y, z, 1] (world)
    qpos (N, nq), qvel (N, nv) float64      the physics state of the frame
    actions        (N, 6) float32           the action applied after the frame (0 where none)
    rewards        (N,) float32             reward of the step that led to the frame (0 at a start)
    episode, step  (N,) int32               episode index and step within it
    split          (N,) uint8               0 train, 1 test; whole episodes go to one side
    source         (N,) uint8               index into the ``sources`` attribute
    texture        (N,) S16                 background texture id of the frame

File attributes: see ``ATTRIBUTES``. Frames are written with HDF5 object times off, so that the
same collection gives the same bytes.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from kpbench.errors import KpbenchError
from kpbench.fileio import file_sha256 as file_sha256  # callers read it from here too

SCHEMA_VERSION = 1
FRAME_COMPRESSION = ("gzip", 1)  # level 1: 5% larger than level 4 here, and 1.6x faster to write
SPLITS = {"train": 0, "test": 1}

# name: (per-frame shape given K, nq, nv; dtype)
FIELDS = {
    "frames": (lambda k, nq, nv: (128, 128, 3), np.uint8),
    "keypoints_2d": (lambda k, nq, nv: (k, 2), np.float32),
    "keypoints_3d": (lambda k, nq, nv: (k, 3), np.float32),
    "camera_matrix": (lambda k, nq, nv: (3, 4), np.float32),
    "qpos": (lambda k, nq, nv: (nq,), np.float64),
    "qvel": (lambda k, nq, nv: (nv,), np.float64),
    "actions": (lambda k, nq, nv: (6,), np.float32),
    "rewards": (lambda k, nq, nv: (), np.float32),
    "episode": (lambda k, nq, nv: (), np.int32),
    "step": (lambda k, nq, nv: (), np.int32),
    "split": (lambda k, nq, nv: (), np.uint8),
    "source": (lambda k, nq, nv: (), np.uint8),
    "texture": (lambda k, nq, nv: (), "S16"),
}
STATE_FIELDS = tuple(name for name in FIELDS if name != "frames")

ATTRIBUTES = (
    "schema_version",
    "kpbench_version",
    "task_id",
    "task_version",
    "domain",
    "background",
    "render_settings",
    "camera_intrinsic",
    "keypoint_names",
    "sources",
    "seed",
    "frames",
    "episodes",
    "test_episodes",
    "command",
    "plan",
    "state_sha256",
)
# Written by every collection, absent from files made before they were introduced.
OPTIONAL_ATTRIBUTES = ("software",)  # the versions that made it (kpbench.software)
JSON_ATTRIBUTES = ("render_settings", "plan", "software")


class DatasetError(KpbenchError):
    """A dataset file that is missing, incomplete, corrupted or of another schema."""


def state_digest(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over every field but the frames: the part of a collection that does not depend on
    the GL driver, and so must be identical wherever the same command runs."""
    digest = hashlib.sha256()
    for name in STATE_FIELDS:
        array = np.ascontiguousarray(arrays[name])
        digest.update(name.encode() + str(array.dtype).encode() + str(array.shape).encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def create(path: str | Path, frames: int, k: int, nq: int, nv: int) -> h5py.File:
    """Creates an empty file of the schema for ``frames`` frames (attributes come later)."""
    file = h5py.File(path, "w")
    for name, (shape, dtype) in FIELDS.items():
        options: dict[str, Any] = {"track_times": False}
        if name == "frames":
            options.update(
                chunks=(1, 128, 128, 3), compression=FRAME_COMPRESSION[0], compression_opts=FRAME_COMPRESSION[1]
            )
        file.create_dataset(name, shape=(frames, *shape(k, nq, nv)), dtype=dtype, **options)
    return file


def write_attributes(file: h5py.File, attributes: dict[str, Any]) -> None:
    missing = set(ATTRIBUTES) - set(attributes)
    if missing:
        raise ValueError(f"dataset attributes missing: {sorted(missing)}")
    for name in (*ATTRIBUTES, *(a for a in OPTIONAL_ATTRIBUTES if a in attributes)):
        value = attributes[name]
        file.attrs[name] = json.dumps(value) if isinstance(value, dict) else value


def read_attributes(file: h5py.File) -> dict[str, Any]:
    info: dict[str, Any] = {}
    for name, value in file.attrs.items():
        if isinstance(value, np.ndarray):
            value = [v.decode() if isinstance(v, bytes) else v for v in value.tolist()]
        elif isinstance(value, np.generic):
            value = value.item()
        if name in JSON_ATTRIBUTES:
            value = json.loads(value)
        info[name] = value
    return info


def open_checked(path: str | Path) -> h5py.File:
    """Opens a dataset for reading and checks its schema; every failure is one DatasetError line
    that names the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such dataset file")
    try:
        file = h5py.File(path, "r")
    except OSError as error:
        reason = str(error).split("(", 1)[-1].rstrip(")") if "(" in str(error) else str(error)
        raise DatasetError(
            f"{path}: not a complete HDF5 file ({reason}); delete it and download or collect it again"
        ) from None
    try:
        check(file, path)
    except DatasetError:
        file.close()
        raise
    return file


def check(file: h5py.File, path: str | Path) -> None:
    version = file.attrs.get("schema_version")
    if version is None:
        raise DatasetError(f"{path}: not a kpbench dataset (no schema_version attribute)")
    if int(version) != SCHEMA_VERSION:
        raise DatasetError(
            f"{path}: schema version {int(version)}, but this kpbench reads version {SCHEMA_VERSION}; "
            "collect or download it again with this version"
        )
    missing = [name for name in ATTRIBUTES if name not in file.attrs]
    missing += [name for name in FIELDS if name not in file]
    if missing:
        raise DatasetError(f"{path}: incomplete dataset, missing {missing}")
    frames = int(file.attrs["frames"])
    wrong = [name for name in FIELDS if file[name].shape[:1] != (frames,)]
    if wrong:
        raise DatasetError(f"{path}: fields {wrong} do not hold {frames} frames")


def verify_state(file: h5py.File, path: str | Path) -> None:
    """Recomputes the state digest: catches corruption outside the frames (the frames' own
    deflate streams carry checksums that every read verifies)."""
    try:
        arrays = {name: file[name][()] for name in STATE_FIELDS}
    except OSError as error:
        raise DatasetError(f"{path}: unreadable data ({error})") from None
    if state_digest(arrays) != file.attrs["state_sha256"]:
        raise DatasetError(f"{path}: state digest mismatch: the file is corrupted; collect or download it again")
