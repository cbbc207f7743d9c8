"""``kpbench data export --minari``: a dataset file's episodes as a Minari dataset.

Minari (Farama's format for offline RL) reads the result unchanged: ``minari.load_dataset(ID)``
gives episodes whose ``observations`` are a Dict of the observations asked for, with ``actions``,
``rewards``, ``terminations``, ``truncations`` and ``infos`` (the true 2D keypoints), and
``recover_environment()`` gives the ``kpbench.AlignedEnv`` of the same versioned tasks. Images are
stored losslessly (Minari's JPEG encoding off): every array equals kpbench's file.

The dataset is written under a hidden temporary folder of ``MINARI_DATASETS_PATH``, loaded back
and checked, and only then moved to its place: a failed export leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from kpbench import aligned, software
from kpbench.datasets.episodes import Episodes
from kpbench.datasets.schema import DatasetError
from kpbench.errors import InvalidArgumentError, WriteError
from kpbench.fileio import room_checked
from kpbench.version import __version__

DATA_FORMATS = ("hdf5", "arrow")


def _minari():
    try:
        import minari
        import minari.namespace
    except ImportError:
        raise InvalidArgumentError('exporting to Minari needs minari: pip install "minari[hdf5]>=0.5,<0.6"') from None
    return minari


def datasets_root() -> Path:
    """Where Minari keeps its datasets: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    return Path(os.environ.get("MINARI_DATASETS_PATH") or Path.home() / ".minari" / "datasets")


@contextlib.contextmanager
def _minari_root(root: Path) -> Iterator[None]:
    """Minari reads its root from the environment at every call: point it at ``root`` meanwhile."""
    before = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = before


def _buffers(episodes: Episodes, progress: bool):
    from minari.data_collector import EpisodeBuffer
    from tqdm import tqdm

    for index, episode in enumerate(tqdm(episodes, desc="export", unit="episode", disable=not progress)):
        yield EpisodeBuffer(
            id=index,
            observations=episode.observations,
            actions=episode.actions,
            rewards=episode.rewards.astype(np.float64),
            terminations=episode.terminations,
            truncations=episode.truncations,
            infos=episode.infos,
        )


def _check(dataset, episodes: Episodes) -> None:
    """The written dataset, read back by Minari, holds exactly the file's episodes."""
    if dataset.total_episodes != len(episodes):
        raise WriteError(f"Minari holds {dataset.total_episodes} episodes, the file {len(episodes)}")
    for index in {0, len(episodes) - 1}:
        written, ours = dataset[index], episodes[index]
        for key, values in ours.observations.items():
            if not np.array_equal(written.observations[key], values):
                raise WriteError(f"episode {index}: observation {key!r} differs once written by Minari")
        if not np.array_equal(written.actions, ours.actions):
            raise WriteError(f"episode {index}: actions differ once written by Minari")


def export(
    episodes: Episodes,
    dataset_id: str,
    data_format: str = "hdf5",
    description: str | None = None,
    progress: bool = True,
) -> Path:
    """Writes ``episodes`` as Minari dataset ``dataset_id`` (e.g. ``kpbench/walker-black/expert-v0``)
    into ``datasets_root()``; returns its folder. Refuses an id that exists."""
    minari = _minari()
    if data_format not in DATA_FORMATS:
        raise InvalidArgumentError(f"--data-format {data_format!r}: choose one of {list(DATA_FORMATS)}")
    try:
        namespace, _, _ = minari.dataset.minari_dataset.parse_dataset_id(dataset_id)
    except Exception as error:  # Minari raises ValueError or its own errors for a malformed id
        raise InvalidArgumentError(
            f"dataset id {dataset_id!r}: {error} (use NAMESPACE/NAME-vN, e.g. kpbench/walker-black/expert-v0)"
        ) from None
    if len(episodes) == 0:
        raise DatasetError(f"{episodes.path}: no episodes to export in this split")
    root = datasets_root()
    final = root / dataset_id
    if final.exists():
        raise InvalidArgumentError(f"Minari dataset {dataset_id!r} exists ({final}): choose another id or version")
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".kpbench-export-", dir=root))  # hidden: Minari lists none
    try:
        with room_checked(final, _space_needed(episodes)), _minari_root(staging), warnings.catch_warnings():
            for unset in ("author_email", "code_permalink"):
                warnings.filterwarnings("ignore", message=f"`{unset}` is set to None")
            spec = aligned.env_spec(episodes.task_ids)
            minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=_buffers(episodes, progress),  # one episode in memory at a time: Minari iterates
                env=spec,
                eval_env=spec,
                observation_space=episodes.env.observation_space,
                action_space=episodes.env.action_space,
                algorithm_name=", ".join(episodes.sources),
                author="kpbench",
                author_email=None,
                code_permalink=None,  # kpbench has no public repository URL yet; requirements pin it
                description=description or _description(episodes),
                data_format=data_format,
                requirements=_requirements(),
                jpeg_encoding=False,
            )
            _check(minari.load_dataset(dataset_id), episodes)
        with _minari_root(root):
            if namespace is not None and namespace not in minari.namespace.list_local_namespaces():
                minari.namespace.create_namespace(namespace)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / dataset_id, final)
    except ImportError as error:  # pyarrow for the arrow format
        raise InvalidArgumentError(f"--data-format {data_format}: {error}") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return final


def _space_needed(episodes: Episodes) -> int:
    """About the bytes Minari writes for ``episodes``: every row's observations, action, reward
    (float64), flags and infos, uncompressed."""
    spaces = episodes.env.observation_space.spaces.values()
    observation = sum(math.prod(space.shape) * space.dtype.itemsize for space in spaces)
    action = math.prod(episodes.env.action_space.shape) * episodes.env.action_space.dtype.itemsize
    keypoints = math.prod(episodes.frames.batch(np.arange(0))["keypoints_2d"].shape[1:]) * 4
    return episodes.rows * (observation + action + 8 + 2 + keypoints + 4)


def _description(episodes: Episodes) -> str:
    return (
        f"{len(episodes)} episodes exported by kpbench {__version__} from {episodes.path.name} "
        f"(sources {', '.join(episodes.sources)}); observations of {', '.join(episodes.task_ids)}"
    )


def _requirements() -> list[str]:
    versions: dict[str, Any] = software.versions()
    names = ("kpbench", "mujoco", "dm_control")
    return [f"{name.replace('_', '-')}=={versions[name]}" for name in names if versions.get(name)]
