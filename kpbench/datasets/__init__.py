"""HDF5 keypoint datasets: collect, catalogue, download with verification, and reuse.

>>> from kpbench import datasets
>>> path = datasets.get("walker-black-10k-v0", generate=True)       # cached, verified
>>> train = datasets.load("walker-black-10k-v0", split="train")     # a torch Dataset
>>> frames = datasets.load(path, split="test", kind="numpy")        # no torch needed
>>> episodes = datasets.load("walker-black-offline-expert-10k-v0", kind="episodes")
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kpbench.errors import InvalidArgumentError
from kpbench.fileio import exclusive_lock, file_sha256

if TYPE_CHECKING:
    from kpbench.datasets import catalogue
    from kpbench.datasets.collection import Plan, collect
    from kpbench.datasets.episodes import Episode, Episodes
    from kpbench.datasets.reader import KeypointFrames
    from kpbench.datasets.schema import DatasetError

# Notices of long operations (a corrupted cache, a local build, stale temporaries) go to stderr
# through logging, where the CLI shows them and a library user may silence them.
LOG = logging.getLogger(__name__)

# Public name -> its module, imported on first access (PEP 562). The functions below import what
# they use when called, so that ``kpbench data --help`` (which imports this package on its way to
# kpbench.datasets.cli) loads neither NumPy nor h5py.
_LAZY = {
    "DatasetError": "kpbench.datasets.schema",
    "Episode": "kpbench.datasets.episodes",
    "Episodes": "kpbench.datasets.episodes",
    "KeypointFrames": "kpbench.datasets.reader",
    "Plan": "kpbench.datasets.collection",
    "collect": "kpbench.datasets.collection",
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value  # looked up once
    return value


__all__ = [
    "DatasetError",
    "Episode",
    "Episodes",
    "KeypointFrames",
    "Plan",
    "collect",
    "get",
    "load",
    "publish",
    "resolve",
    "verify",
]


def resolve(name_or_path: str | os.PathLike) -> Path:
    """A file path for a catalogue name (its cache path, which must exist) or a path."""
    from kpbench.datasets import catalogue
    from kpbench.datasets.schema import DatasetError

    path = Path(name_or_path)
    if path.suffix == ".h5" or path.exists():
        return path
    entry = catalogue.lookup(str(name_or_path), catalogue.load())
    cached = catalogue.cache_path(str(name_or_path))
    if not cached.exists():
        raise DatasetError(f"dataset {name_or_path!r} is not in the cache ({cached}): run `{get_command(entry)}`")
    return cached


def get_command(entry: catalogue.Entry) -> str:
    """The command that puts ``entry`` in the cache: a download where a URL is known, else a
    local collection."""
    downloadable = entry.urls or os.environ.get("KPBENCH_DATA_URL")
    return f"kpbench data get {entry.name}" + ("" if downloadable else " --generate")


def load(
    name_or_path: str | os.PathLike,
    split: str = "train",
    kind: str = "torch",
    observations: Sequence[str] | None = None,
):
    """The frames of ``split`` with their keypoints and state: a ``torch.utils.data.Dataset``
    (``kind="torch"``) or a ``KeypointFrames`` (``kind="numpy"``, no torch needed); or, with
    ``kind="episodes"``, its whole episodes (``Episodes``: observations of each of
    ``observations`` (default: every one), actions, rewards, terminations, truncations, infos),
    as Minari has them."""
    if kind == "episodes":
        from kpbench.aligned import OBSERVATIONS
        from kpbench.datasets.episodes import Episodes

        return Episodes(resolve(name_or_path), split, OBSERVATIONS if observations is None else observations)
    from kpbench.datasets.reader import KeypointFrames

    frames = KeypointFrames(resolve(name_or_path), split)
    if kind == "numpy":
        return frames
    if kind != "torch":
        raise InvalidArgumentError(f"kind {kind!r} is not 'torch', 'numpy' or 'episodes'")
    from kpbench.datasets.torch_dataset import KeypointDataset

    return KeypointDataset(frames)


def _reuse(final: Path, entry: catalogue.Entry) -> bool:
    """Whether the cached ``final`` is ``entry``'s file: the same sha256, or a local build (frames
    from this machine's GL) whose state and every frame check out. Verified once, then trusted
    until the file changes (``catalogue.is_verified``); one that fails is removed, with a notice."""
    from kpbench.datasets import catalogue, schema
    from kpbench.datasets.schema import DatasetError

    if not final.exists():
        return False
    if catalogue.is_verified(final, entry):
        return True
    try:
        sha256 = file_sha256(final)
        if sha256 != entry.sha256:
            _verify(final, entry, sha256)
        catalogue.mark_verified(final, entry)
        return True
    except DatasetError as problem:
        LOG.warning("%s; fetching it again", str(problem).removesuffix(f"; {schema.FIX}"))
        catalogue.forget_verified(final)
        final.unlink()
        return False


def get(name: str, generate: bool = False, progress: bool = True, catalogue_path: str | None = None) -> Path:
    """The verified cache path of catalogue dataset ``name``: reused if it checks out, else
    downloaded (``$KPBENCH_DATA_URL`` first, then the catalogue's URLs), else, with
    ``generate=True``, collected here. A cached file is verified in full the first time it is
    returned and whenever it has changed since; the next ``get`` of the unchanged file is instant."""
    from kpbench.datasets import catalogue

    entry = catalogue.lookup(name, catalogue.load(catalogue_path))
    final = catalogue.cache_path(name)
    # One get of a name at a time: two at once appended to one .part, and the second reported a
    # sha256 mismatch. The second waits, then reuses what the first verified.
    waiting = functools.partial(LOG.warning, "another kpbench is getting %s; waiting for it", name)
    with exclusive_lock(catalogue.lock_path(final), waiting):
        return _get(name, entry, final, generate, progress)


def _get(name: str, entry: catalogue.Entry, final: Path, generate: bool, progress: bool) -> Path:
    """``get``'s work, under the lock of ``final``."""
    from kpbench.datasets import catalogue, collection, download
    from kpbench.datasets.schema import DatasetError

    collection.clean_folder(final)
    if _reuse(final, entry):
        return final
    mirror = os.environ.get("KPBENCH_DATA_URL")
    urls = ([f"{mirror.rstrip('/')}/{name}.h5"] if mirror else []) + list(entry.urls)
    try:
        path = download.fetch(urls, final, entry.sha256, entry.size, progress=progress)
    except DatasetError as error:
        bad_mirror = mirror and not download.supported(mirror)
        hint = " (set KPBENCH_DATA_URL to a mirror's URL, or unset it)" if bad_mirror else ""
        if not generate:
            raise DatasetError(
                f"{error}{hint}; regenerate it locally with: kpbench data get {name} --generate "
                f"(runs `{entry.collect_command}`)"
            ) from None
        LOG.warning("%s%s; generating it locally", error, hint)
        path = collection.collect(
            entry.plan,
            final,
            progress=progress,
            expected_state_sha256=entry.state_sha256,
            policy_files=entry.policy_files(),
        )
    catalogue.mark_verified(path, entry)
    return path


def _verify(path: Path, entry: catalogue.Entry | None, sha256: str | None = None) -> dict[str, Any]:
    """``verify``'s report on ``path``, checked against ``entry`` where one is given (``sha256``:
    the file's, where already known)."""
    from kpbench.datasets import chunks, columns, schema
    from kpbench.datasets.schema import DatasetError

    with schema.open_checked(path) as file:
        columns.read(file, path, digest=True)
        info = schema.read_attributes(file)
    chunks.verify_frames(path)
    report = {
        "file": str(path),
        "sha256": sha256 or file_sha256(path),
        "frames": info["frames"],
        "schema_version": info["schema_version"],
        "state_sha256": info["state_sha256"],
    }
    if entry is not None:
        if report["sha256"] == entry.sha256:
            report["catalogue"] = "sha256 matches the catalogue"
        elif info["state_sha256"] == entry.state_sha256:
            report["catalogue"] = "a local build: frames from this machine's GL, everything else matches"
        else:
            raise DatasetError(f"{path}: sha256 and contents differ from catalogue entry {entry.name!r}")
    return report


def verify(path: str | os.PathLike, catalogue_path: str | None = None) -> dict[str, Any]:
    """Checks a file's schema, its state digest, every frame's deflate checksum and, for a
    catalogue dataset (a file named after one), its sha256. Returns a report; raises
    DatasetError on the first problem."""
    from kpbench.datasets import catalogue

    path = Path(path)
    return _verify(path, catalogue.load(catalogue_path).get(path.stem))


def publish(path: str | os.PathLike, urls: tuple[str, ...] = ()) -> dict[str, Any]:
    """The catalogue entry for a verified file (named after it: the name must be a dataset name)."""
    from kpbench.datasets import catalogue, episodes, schema

    path = Path(path)
    verify(path)
    catalogue.check_name(path.stem)
    with schema.open_checked(path) as file:
        info = schema.read_attributes(file)
    plan = info["plan"]
    return {
        "name": path.stem,
        "description": f"{info['frames']} frames of {info['task_id']} ({', '.join(info['sources'])})",
        "collect": {
            "task": plan["task_id"],
            "frames": plan["frames"],
            "sources": plan["sources"],
            "seed": plan["seed"],
            "episode_steps": plan["episode_steps"],
            "shards": plan["shards"],
        },
        "urls": list(urls),
        **({"policies": policies} if (policies := _policy_digests(plan["sources"])) else {}),
        "sha256": file_sha256(path),
        "state_sha256": info["state_sha256"],
        "size": path.stat().st_size,
        "frames": info["frames"],
        **({"returns": summary} if (summary := episodes.returns_summary(path)) else {}),
        "attributes": {
            k: info[k]
            for k in ("task_id", "background", "keypoint_names", "episodes", "kpbench_version", "software")
            if k in info
        },
    }


def _policy_digests(specs: list[str]) -> dict[str, str]:
    """The sha256 of each policy source's file, where it is at hand (as when just collected)."""
    from kpbench.datasets import sources

    paths = [sources.parse(spec).path for spec in specs if spec.startswith("policy:")]
    return {str(path): file_sha256(path) for path in paths if path.is_file()}
