"""``kpbench data export --minari``: a dataset file's episodes as a Minari dataset.

Minari (Farama's format for offline RL) reads the result unchanged: ``minari.load_dataset(ID)``
gives episodes whose ``observations`` are the observations asked for, with ``actions``,
``rewards``, ``terminations``, ``truncations`` and ``infos`` (the true 2D keypoints). Images are
stored losslessly (Minari's JPEG encoding off): every array equals kpbench's file.

What offline RL libraries read without glue:

- **One observation is its own Box**, not a one-key Dict (d3rlpy's ``get_minari`` refuses a Dict),
  and ``recover_environment()`` is then that task itself (``kpbench.make(task)``); several are a
  Dict and the ``kpbench.AlignedEnv`` of exactly those tasks. Either way the recovered env computes
  only the exported observations (a joints export renders nothing and runs no detector).
- **Reference scores**: ``ref_min_score`` and ``ref_max_score`` (so ``minari.get_normalized_score``
  works) are the mean returns of the catalogue's random and expert offline datasets of the same
  robot and background (``reference_scores``); the description says which.
- **The split**: each episode's metadata says ``split`` (train or test) and its episode number in
  the file, and the description names the split; ``export_splits`` writes the train episodes as
  ``ID`` and the held-out ones beside it as ``held_out_id(ID)`` (``…/expert-test-v0``).
- **No remote copy**: Minari prints ``minari download ID`` for every dataset; the description says
  that none exists and how to make the dataset again.

The dataset is written under a hidden temporary folder of ``MINARI_DATASETS_PATH``, loaded back
and checked, and only then moved to its place: a failed export leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import shutil
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec

from kpbench import aligned, registry, software
from kpbench.datasets import catalogue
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


@dataclasses.dataclass(frozen=True)
class ReferenceScores:
    """Minari's ``ref_min_score`` and ``ref_max_score``, and where they come from (a sentence)."""

    min: float
    max: float
    source: str


def reference_scores(episodes: Episodes, catalogue_path: str | None = None) -> ReferenceScores | None:
    """The mean returns of the catalogue's random and expert offline datasets of ``episodes``'
    robot and background, where it has both and ``episodes`` are whole episodes of the same
    length as theirs (scores of 1000-step episodes mean nothing for 20-step ones); else None."""
    task = registry.spec(episodes.task_ids[0])
    lengths = set(episodes.episode_steps)
    found: dict[str, catalogue.Entry] = {}
    for entry in catalogue.load(catalogue_path).values():
        spec = registry.spec(entry.plan.task_id)
        for quality in ("random", "expert"):
            if (
                f"-offline-{quality}-" in entry.name
                and (spec.domain, spec.background) == (task.domain, task.background)
                and entry.mean_return is not None
                and lengths == {entry.plan.episode_steps - 1}
            ):
                found.setdefault(quality, entry)
    if len(found) < 2:
        return None
    random, expert = found["random"], found["expert"]
    return ReferenceScores(
        random.mean_return,
        expert.mean_return,
        f"ref_min_score {random.mean_return:g} and ref_max_score {expert.mean_return:g} are the mean returns "
        f"of kpbench's catalogue datasets {random.name} ({', '.join(random.plan.sources)}) and {expert.name} "
        f"({', '.join(expert.plan.sources)}; @ gives the action noise): the same robot and background",
    )


def held_out_id(dataset_id: str) -> str:
    """The id of the held-out twin of ``dataset_id``: ``kpbench/walker-black/expert-v0`` ->
    ``kpbench/walker-black/expert-test-v0``."""
    namespace, name, version = _parse(dataset_id)
    return "/".join(filter(None, [namespace, f"{name}-test-v{version}"]))


def _parse(dataset_id: str) -> tuple[str | None, str, int]:
    minari = _minari()
    try:
        namespace, name, version = minari.dataset.minari_dataset.parse_dataset_id(dataset_id)
    except Exception as error:  # Minari raises ValueError or its own errors for a malformed id
        raise InvalidArgumentError(
            f"dataset id {dataset_id!r}: {error} (use NAMESPACE/NAME-vN, e.g. kpbench/walker-black/expert-v0)"
        ) from None
    if version is None:
        raise InvalidArgumentError(f"dataset id {dataset_id!r} has no version: end it with -vN, e.g. -v0")
    return namespace, name, version


def _one_key(episodes: Episodes) -> str | None:
    """The observation key of a one-observation export (stored as that Box), else None (a Dict)."""
    keys = episodes.observation_keys
    return keys[0] if len(keys) == 1 else None


def _buffers(episodes: Episodes, progress: bool):
    from minari.data_collector import EpisodeBuffer
    from tqdm import tqdm

    key = _one_key(episodes)
    for index, episode in enumerate(tqdm(episodes, desc="export", unit="episode", disable=not progress)):
        yield EpisodeBuffer(
            id=index,
            observations=episode.observations if key is None else episode.observations[key],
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
    one_key = _one_key(episodes)
    for index in {0, len(episodes) - 1}:
        written, ours = dataset[index], episodes[index]
        observations = written.observations if one_key is None else {one_key: written.observations}
        for key, values in ours.observations.items():
            if not np.array_equal(observations[key], values):
                raise WriteError(f"episode {index}: observation {key!r} differs once written by Minari")
        if not np.array_equal(written.actions, ours.actions):
            raise WriteError(f"episode {index}: actions differ once written by Minari")


def export(
    episodes: Episodes,
    dataset_id: str,
    data_format: str = "hdf5",
    description: str | None = None,
    progress: bool = True,
    scores: ReferenceScores | None = None,
) -> Path:
    """Writes ``episodes`` as Minari dataset ``dataset_id`` (e.g. ``kpbench/walker-black/expert-v0``)
    into ``datasets_root()``; returns its folder. Refuses an id that exists. ``scores``: the
    reference scores to record (default ``reference_scores(episodes)``, where the catalogue has them)."""
    minari = _minari()
    if data_format not in DATA_FORMATS:
        raise InvalidArgumentError(f"--data-format {data_format!r}: choose one of {list(DATA_FORMATS)}")
    namespace, _, _ = _parse(dataset_id)
    if len(episodes) == 0:
        raise DatasetError(f"{episodes.path}: no episodes to export in this split")
    root = datasets_root()
    final = root / dataset_id
    if final.exists():
        raise InvalidArgumentError(f"Minari dataset {dataset_id!r} exists ({final}): choose another id or version")
    scores = scores or reference_scores(episodes)
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".kpbench-export-", dir=root))  # hidden: Minari lists none
    try:
        with room_checked(final, _space_needed(episodes)), _minari_root(staging), warnings.catch_warnings():
            for unset in ("author_email", "code_permalink"):
                warnings.filterwarnings("ignore", message=f"`{unset}` is set to None")
            spec = _env_spec(episodes)
            key = _one_key(episodes)
            space = episodes.env.observation_space
            dataset = minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=_buffers(episodes, progress),  # one episode in memory at a time: Minari iterates
                env=spec,
                eval_env=spec,
                observation_space=space if key is None else space[key],
                action_space=episodes.env.action_space,
                algorithm_name=", ".join(episodes.sources),
                author="kpbench",
                author_email=None,
                code_permalink=None,  # kpbench has no public repository URL yet; requirements pin it
                description=description or _description(episodes, scores),
                data_format=data_format,
                requirements=_requirements(),
                jpeg_encoding=False,
            )
            # Set here, not through create_dataset_from_buffers: given a ref_max_score, it builds
            # the eval env (rendering, a detector) only to leave it open.
            extra = {"ref_min_score": scores.min, "ref_max_score": scores.max} if scores else {}
            dataset.storage.update_metadata({**extra, "kpbench_split": episodes.split})
            dataset.storage.update_episode_metadata(
                {"split": split, "kpbench_episode": number} for number, split in episodes.episode_splits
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


def export_splits(
    path: str | os.PathLike,
    dataset_id: str,
    observations: Sequence[str],
    data_format: str = "hdf5",
    progress: bool = True,
) -> list[Path]:
    """The train episodes of dataset file ``path`` as ``dataset_id`` and its test episodes as
    ``held_out_id(dataset_id)``, both or neither (a failed second export removes the first)."""
    ids = [dataset_id, held_out_id(dataset_id)]
    for taken in (i for i in ids if (datasets_root() / i).exists()):
        raise InvalidArgumentError(f"Minari dataset {taken!r} exists ({datasets_root() / taken}): choose another id")
    written: list[Path] = []
    try:
        for split, split_id in zip(("train", "test"), ids):
            episodes = Episodes(path, split, observations)
            try:
                written.append(export(episodes, split_id, data_format, progress=progress))
            finally:
                episodes.close()
    except BaseException:
        for folder in written:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    return written


def _env_spec(episodes: Episodes) -> EnvSpec:
    """The spec ``recover_environment()`` makes: a one-observation export's task itself (its Box
    observation), else the aligned env of exactly the exported tasks. Neither renders a frame
    unless an exported observation needs one."""
    if _one_key(episodes) is None:
        return aligned.env_spec(episodes.task_ids)
    return gym.spec(registry.spec(episodes.task_ids[0]).gym_id)


def _space_needed(episodes: Episodes) -> int:
    """About the bytes Minari writes for ``episodes``: every row's observations, action, reward
    (float64), flags and infos, uncompressed."""
    spaces = episodes.env.observation_space.spaces.values()  # a Dict, even of one observation
    observation = sum(math.prod(space.shape) * space.dtype.itemsize for space in spaces)
    action = math.prod(episodes.env.action_space.shape) * episodes.env.action_space.dtype.itemsize
    keypoints = math.prod(episodes.frames.batch(np.arange(0))["keypoints_2d"].shape[1:]) * 4
    return episodes.rows * (observation + action + 8 + 2 + keypoints + 4)


def _description(episodes: Episodes, scores: ReferenceScores | None) -> str:
    split = {
        "train": "the train split (the held-out episodes are not in it)",
        "test": "the test split (held-out episodes: evaluate on them, do not train on them)",
        "all": "all episodes, train and test (each episode's metadata says its split)",
    }[episodes.split]
    return (
        f"{len(episodes)} episodes exported by kpbench {__version__} from {episodes.path.name}: {split} "
        f"(sources {', '.join(episodes.sources)}); observations of {', '.join(episodes.task_ids)}. "
        + (f"{scores.source}. " if scores else "No reference scores: kpbench's catalogue has none for these episodes. ")
        + "There is no remote copy (`minari download` does not apply): make it again with "
        f"`kpbench data get {episodes.path.stem} --generate` and `kpbench data export`."
    )


def _requirements() -> list[str]:
    versions: dict[str, Any] = software.versions()
    names = ("kpbench", "mujoco", "dm_control")
    return [f"{name.replace('_', '-')}=={versions[name]}" for name in names if versions.get(name)]
