"""The HDF5 layout of a kpbench keypoint dataset (schema version 1), and its checks.

One row per frame, every dataset flat over the N frames. ``FIELDS`` (the datasets) and
``FILE_ATTRIBUTES`` are the one description of the layout: they drive ``create``, what collection
writes, what the reader yields per item, ``check`` and ``state_sha256``; ``describe()`` renders
them as the schema tables of docs/datasets.md (a test keeps the two equal). Sizes are never
assumed: a collection takes them from its task (``Dims``), a reader from the file's own shapes
(``file_dims``). Everything is written with HDF5 object times off, so that the same collection
gives the same bytes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import operator
import types
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from kpbench.errors import KpbenchError
from kpbench.lazy import lazy_module

h5py = lazy_module("h5py")  # executed on first use: importing this module stays cheap

SCHEMA_VERSION = 1
SPLITS = {"train": 0, "test": 1}
# Deflate expands a stream at most about 1032-fold: a compressed field that declares more than
# that many times the file's size cannot be in the file.
DEFLATE_MAX_RATIO = 1032
FIX = "download or collect it again"


@dataclasses.dataclass(frozen=True)
class Dims:
    """The sizes that the per-frame shapes of ``FIELDS`` are made of."""

    height: int  # H: frame rows, the task's render height
    width: int  # W: frame columns, the task's render width
    keypoints: int  # K
    nq: int
    nv: int
    actions: int  # A: the action size


# The names of Dims' sizes in the docs' shapes.
SYMBOLS = {"height": "H", "width": "W", "keypoints": "K", "nq": "nq", "nv": "nv", "actions": "A"}


@dataclasses.dataclass(frozen=True)
class Field:
    """One dataset of the file: a row of ``shape`` (sizes as ``Dims`` names or numbers) per frame."""

    name: str
    shape: tuple[str | int, ...]
    dtype: str
    meaning: str
    item: str | None = ""  # the key of reader items that carries it (default: its name); None: none
    state: bool = True  # covered by state_sha256: false only where the GL driver decides the bytes
    deflate: int | None = None  # zlib level, one row per chunk; None: contiguous and uncompressed

    def __post_init__(self) -> None:
        if self.item == "":
            object.__setattr__(self, "item", self.name)

    def row_shape(self, dims: Dims) -> tuple[int, ...]:
        """The shape of one frame's row, for a file of sizes ``dims``."""
        return tuple(getattr(dims, size) if isinstance(size, str) else size for size in self.shape)

    def shape_text(self) -> str:
        """The docs' form of the shape, ``(N, K, 2)``."""
        sizes = ["N", *(SYMBOLS[size] if isinstance(size, str) else str(size) for size in self.shape)]
        return f"({', '.join(sizes)}{',' if len(sizes) == 1 else ''})"


def _by_name(*records: Any) -> Mapping[str, Any]:
    return types.MappingProxyType({record.name: record for record in records})


# The order is the order of creation and of writing, which places every dataset in the file:
# changing it changes the bytes.
FIELDS: Mapping[str, Field] = _by_name(
    Field(
        "frames",
        ("height", "width", 3),
        "uint8",
        "RGB frame; one frame per chunk, deflate (zlib) level 1",
        item="frame",
        state=False,
        deflate=1,  # 5% larger than level 4 here, and 1.6x faster to write
    ),
    Field("keypoints_2d", ("keypoints", 2), "float32", "pixel (x, y) of the true keypoints in the frame"),
    Field(
        "keypoints_3d",
        ("keypoints", 3),
        "float32",
        "the same points in the camera frame (x right, y up, looking along -z)",
    ),
    Field(
        "camera_matrix",
        (3, 4),
        "float32",
        "world → pixel: (u / s, v / s) of `matrix @ [x, y, z, 1]` (the camera tracks the robot)",
    ),
    Field(
        "qpos",
        ("nq",),
        "float64",
        "the physics positions; `env.restore(concat(qpos, qvel), texture)` redraws the frame",
    ),
    Field("qvel", ("nv",), "float64", "the physics velocities"),
    Field(
        "actions",
        ("actions",),
        "float32",
        "the action applied after the frame (zeros where none: last frame of an episode, poses)",
    ),
    Field("rewards", (), "float32", "the reward of the step that led to the frame (0 at an episode's start)"),
    Field("episode", (), "int32", "episode index"),
    Field("step", (), "int32", "step within the episode"),
    Field(
        "split",
        (),
        "uint8",
        "0 train, 1 test: whole episodes, about 10% of each source's, to one side",
        item=None,
    ),
    Field("source", (), "uint8", "index into the `sources` attribute"),
    Field(
        "texture",
        (),
        "S16",
        "background texture id (`train-042`) or the background's name",
        item=None,
    ),
)
STATE_FIELDS = tuple(name for name, field in FIELDS.items() if field.state)


@dataclasses.dataclass(frozen=True)
class Attribute:
    """One attribute of the file."""

    name: str
    meaning: str
    as_json: bool = False  # stored as a JSON string
    required: bool = True  # false: written by every collection, absent from files made before it


# The order is the order of writing, which places them in the file.
FILE_ATTRIBUTES: Mapping[str, Attribute] = _by_name(
    Attribute("schema_version", f"the version of this layout ({SCHEMA_VERSION})"),
    Attribute("kpbench_version", "the kpbench that collected it"),
    Attribute("task_id", "the versioned task id"),
    Attribute("task_version", "the task's version"),
    Attribute("domain", "the task's domain (`cheetah`, `walker`)"),
    Attribute("background", "the task's background"),
    Attribute("render_settings", "the task's render settings", as_json=True),
    Attribute("camera_intrinsic", "the camera's 3x3 intrinsic matrix"),
    Attribute("keypoint_names", "the names of the K keypoints"),
    Attribute("sources", "where the frames came from, in the order of the `source` dataset"),
    Attribute("seed", "the collection's seed"),
    Attribute("frames", "the number of frames, N"),
    Attribute("episodes", "the number of episodes"),
    Attribute("test_episodes", "the episodes of the test split"),
    Attribute("command", "the collect command that reproduces the file"),
    Attribute("plan", "the collection's `Plan`, which `command` spells out", as_json=True),
    Attribute("state_sha256", "a sha256 over every dataset but `frames`"),
    Attribute(
        "software",
        "the kpbench, mujoco, dm_control, gymnasium, torch, rsl-rl-lib and onnxruntime versions that "
        "collected it; files made before it was introduced lack it and still read",
        as_json=True,
        required=False,
    ),
)
ATTRIBUTES = tuple(name for name, attribute in FILE_ATTRIBUTES.items() if attribute.required)
OPTIONAL_ATTRIBUTES = tuple(name for name, attribute in FILE_ATTRIBUTES.items() if not attribute.required)
JSON_ATTRIBUTES = tuple(name for name, attribute in FILE_ATTRIBUTES.items() if attribute.as_json)


class DatasetError(KpbenchError):
    """A dataset file that is missing, incomplete, corrupted or of another schema."""


def describe() -> str:
    """The schema as the Markdown tables of docs/datasets.md: datasets, sizes, attributes."""
    lines = ["| dataset | shape, dtype | meaning |", "|---|---|---|"]
    lines += [f"| `{f.name}` | {f.shape_text()} {f.dtype} | {f.meaning} |" for f in FIELDS.values()]
    lines += [
        "",
        "H x W is the task's render size, K its number of keypoints, nq and nv the sizes of its",
        "physics state, A its action size; a reader takes them from the file's shapes.",
        "",
        "| attribute | meaning |",
        "|---|---|",
    ]
    for attribute in FILE_ATTRIBUTES.values():
        notes = [note for note, on in (("JSON", attribute.as_json), ("optional", not attribute.required)) if on]
        suffix = f" ({', '.join(notes)})" if notes else ""
        lines.append(f"| `{attribute.name}` | {attribute.meaning}{suffix} |")
    return "\n".join(lines) + "\n"


def state_digest(arrays: dict[str, np.ndarray]) -> str:
    """sha256 over every field but the frames: the part of a collection that does not depend on
    the GL driver, and so must be identical wherever the same command runs."""
    digest = hashlib.sha256()
    for name in STATE_FIELDS:
        array = np.ascontiguousarray(arrays[name])
        digest.update(name.encode() + str(array.dtype).encode() + str(array.shape).encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def create(path: str | Path, frames: int, dims: Dims) -> h5py.File:
    """A new file, open for writing, with every dataset of ``FIELDS`` for ``frames`` frames of
    sizes ``dims``, all empty (attributes come later)."""
    file = h5py.File(path, "w")
    for field in FIELDS.values():
        shape = (frames, *field.row_shape(dims))
        options: dict[str, Any] = {"track_times": False}
        if field.deflate is not None:
            options.update(chunks=(1, *shape[1:]), compression="gzip", compression_opts=field.deflate)
        file.create_dataset(field.name, shape=shape, dtype=field.dtype, **options)
    return file


def file_dims(file: h5py.File, path: str | Path) -> Dims:
    """The sizes of ``file``, read from its datasets' shapes; DatasetError where the shapes do
    not fit ``FIELDS`` or two of them disagree on a size."""
    sizes: dict[str, int] = {}
    for field in FIELDS.values():
        row = file[field.name].shape[1:]
        if len(row) != len(field.shape):
            raise DatasetError(f"{path}: field {field.name} has rows of shape {row}, not {field.shape_text()}")
        for size, actual in zip(field.shape, row):
            expected = sizes.setdefault(size, actual) if isinstance(size, str) else size
            if actual != expected:
                raise DatasetError(f"{path}: field {field.name} has rows of shape {row}, not {field.shape_text()}")
    return Dims(**sizes)


def write_attributes(file: h5py.File, attributes: dict[str, Any]) -> None:
    """Writes ``attributes`` (every required one of ``FILE_ATTRIBUTES``, JSON ones as dicts) to
    ``file``; returns nothing, raises ValueError where one is missing."""
    missing = set(ATTRIBUTES) - set(attributes)
    if missing:
        raise ValueError(f"dataset attributes missing: {sorted(missing)}")
    for name, attribute in FILE_ATTRIBUTES.items():
        if name in attributes:
            value = attributes[name]
            file.attrs[name] = json.dumps(value) if attribute.as_json else value


def read_attributes(file: h5py.File) -> dict[str, Any]:
    """Every attribute of ``file`` as plain Python values (lists, str, int), JSON ones parsed."""
    info: dict[str, Any] = {}
    for name, value in file.attrs.items():
        if isinstance(value, np.ndarray):
            try:
                value = [v.decode() if isinstance(v, bytes) else v for v in value.tolist()]
            except UnicodeDecodeError:
                problem = f"attribute {name} holds names that are not UTF-8 text"
                raise DatasetError(f"{file.filename}: {problem}; {FIX}") from None
        elif isinstance(value, np.generic):
            value = value.item()
        if name in JSON_ATTRIBUTES:
            value = json.loads(value)
        info[name] = value
    return info


def _reason(error: Exception) -> str:
    """h5py's own reason, ``bad object header version number``, without its call chain."""
    text = str(error)
    return text.split("(", 1)[-1].rstrip(")") if "(" in text else text


@contextlib.contextmanager
def reading(path: str | Path) -> Iterator[None]:
    """A block in which the errors h5py raises on a damaged file (OSError, KeyError, ValueError,
    ...) become one DatasetError that names ``path``; yields nothing."""
    try:
        yield
    except DatasetError:
        raise
    except (OSError, KeyError, ValueError, TypeError, IndexError, RuntimeError) as error:
        raise DatasetError(f"{path}: damaged HDF5 structure ({_reason(error)}); {FIX}") from None


def open_checked(path: str | Path) -> h5py.File:
    """Opens a dataset for reading and checks its schema; returns the open file. Every failure is
    one DatasetError line that names the file and the problem."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such dataset file")
    try:
        file = h5py.File(path, "r")
    except OSError as error:
        raise DatasetError(f"{path}: not a complete HDF5 file ({_reason(error)}); delete it and {FIX}") from None
    try:
        with reading(path):
            check(file, path)
    except DatasetError:
        file.close()
        raise
    return file


def _integer(file: h5py.File, name: str, path: str | Path) -> int:
    """Attribute ``name`` of ``file`` as an int; DatasetError where it is not one."""
    value = file.attrs[name]
    try:
        return operator.index(value)
    except TypeError:
        raise DatasetError(f"{path}: attribute {name} is {str(value)[:40]!r}, not an integer; {FIX}") from None


def _check_attributes(file: h5py.File, path: str | Path) -> None:
    """DatasetError where a required attribute is missing or not of its kind; an unreadable one
    raises h5py's error (``reading`` names the file)."""
    missing = [name for name in ATTRIBUTES if name not in file.attrs]
    if missing:
        raise DatasetError(f"{path}: incomplete dataset, missing attributes {missing}; {FIX}")
    _integer(file, "frames", path)
    for name, value in file.attrs.items():  # reads every one: a damaged heap fails here, not later
        try:
            if name in JSON_ATTRIBUTES:
                json.loads(value)
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: attribute {name} is not a JSON string; {FIX}") from None
    if not isinstance(file.attrs["state_sha256"], str):
        raise DatasetError(f"{path}: attribute state_sha256 is not a string; {FIX}")


def _check_fields(file: h5py.File, path: str | Path) -> None:
    """DatasetError where a field is missing or is something else than a dataset of the file."""
    missing = [name for name in FIELDS if name not in file]
    if missing:
        raise DatasetError(f"{path}: incomplete dataset, missing fields {missing}; {FIX}")
    for name in FIELDS:
        link = file.get(name, getlink=True)
        kind = type(link).__name__ if not isinstance(link, h5py.HardLink) else type(file[name]).__name__.lower()
        if kind != "dataset":
            raise DatasetError(f"{path}: field {name} is a {kind}, not a dataset stored in the file; {FIX}")


def _check_storage(file: h5py.File, path: str | Path) -> None:
    """DatasetError where a field declares more data than the file holds: a small file that
    declares 10^8 frames must fail here, before anything allocates gigabytes for it."""
    size = file.id.get_filesize()
    for name in FIELDS:
        dataset = file[name]
        layout = dataset.id.get_create_plist().get_layout()
        if layout == h5py.h5d.CHUNKED:
            chunks = math.prod(-(-n // c) for n, c in zip(dataset.shape, dataset.chunks))
            held = dataset.id.get_num_chunks() == chunks and dataset.nbytes <= DEFLATE_MAX_RATIO * size
        elif layout == h5py.h5d.CONTIGUOUS:
            offset = dataset.id.get_offset()  # None where nothing was written, or elsewhere
            held = dataset.nbytes == 0 or (offset is not None and offset + dataset.nbytes <= size)
        else:
            held = layout == h5py.h5d.COMPACT  # in the object header itself; virtual: other files
        if not held:
            raise DatasetError(
                f"{path}: field {name} declares {dataset.shape[0]} frames ({dataset.nbytes:,} bytes) that this "
                f"{size:,}-byte file does not hold: it is truncated or corrupted; {FIX}"
            )


def check(file: h5py.File, path: str | Path) -> None:
    """Checks that ``file`` holds this schema: its version, every required attribute, and every
    field of ``FIELDS`` as a dataset with its dtype, ``frames`` rows, shapes of one set of sizes
    and the data it declares within the file. Reads metadata only. Returns nothing; raises
    DatasetError on the first problem."""
    if "schema_version" not in file.attrs:
        raise DatasetError(f"{path}: not a kpbench dataset (no schema_version attribute)")
    version = _integer(file, "schema_version", path)
    if version != SCHEMA_VERSION:
        raise DatasetError(
            f"{path}: schema version {version}, but this kpbench reads version {SCHEMA_VERSION}; "
            "collect or download it again with this version"
        )
    _check_attributes(file, path)
    _check_fields(file, path)
    frames = int(file.attrs["frames"])
    wrong = [name for name in FIELDS if file[name].shape[:1] != (frames,)]
    if wrong:
        raise DatasetError(f"{path}: fields {wrong} do not hold {frames} frames")
    wrong = [name for name, field in FIELDS.items() if file[name].dtype != np.dtype(field.dtype)]
    if wrong:
        raise DatasetError(f"{path}: fields {wrong} are not of the schema's dtypes")
    file_dims(file, path)
    _check_storage(file, path)
