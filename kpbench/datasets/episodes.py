"""Whole episodes of a dataset file, with every observation aligned step by step.

A file stores one row per frame: the frame, the true keypoints, the physics state, the action
applied after the frame and the reward of the step that led to it. An episode of T steps is T + 1
rows. Here it becomes what offline RL expects (Minari's layout): ``observations`` (T + 1 rows of
each observation asked for), ``actions``, ``rewards``, ``terminations`` and ``truncations`` (T
each), ``infos`` (T + 1 rows). Every observation is made by the task's own provider from the row's
``StepView`` (state, true keypoints, frame), so it equals what ``kpbench.make(task)`` returned
when the frame was collected; the learned keypoints are the detector's on the stored frame.

None of cheetah's and walker's tasks terminates: an episode ends when it is truncated, by the
time limit (1000 steps) or by the collection's episode length.

>>> episodes = datasets.load("walker-black-offline-expert-10k-v0", kind="episodes")
>>> episode = episodes[0]
>>> episode.observations["learned_kp"].shape, episode.actions.shape
((1001, 26), (1000, 6))
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from kpbench import aligned, registry
from kpbench.datasets import columns, schema
from kpbench.datasets.reader import KeypointFrames
from kpbench.datasets.schema import DatasetError
from kpbench.errors import InvalidArgumentError
from kpbench.observations import StepView

DETECTOR_BATCH = 256  # frames per detector call: large batches gain nothing past this on 2 cores
ACTION_SOURCES = ("random", "policy:")  # the sources whose rows are steps of an MDP (poses are not)


@dataclasses.dataclass
class Episode:
    """One episode: T + 1 observations (a Dict of arrays), T actions, rewards, terminations and
    truncations, T + 1 infos."""

    id: int
    source: str
    texture: str
    observations: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray]

    @property
    def total_steps(self) -> int:
        """T, the number of steps (actions)."""
        return len(self.actions)

    @property
    def episode_return(self) -> float:
        """The sum of the episode's rewards."""
        return float(np.sum(self.rewards, dtype=np.float64))


def episode_returns(path: str | os.PathLike) -> dict[int, float]:
    """Each episode's return, from the rewards alone (no frame is read)."""
    with schema.open_checked(Path(path)) as file:
        c = columns.read(file, Path(path))  # episodes numbered 0, 1, ...: bincount stays small
    episode, step, rewards = c["episode"], c["step"], c["rewards"]
    keep = step > 0  # the reward stored on an episode's first row led to nothing
    totals = np.bincount(episode[keep], weights=rewards[keep].astype(np.float64), minlength=int(episode.max()) + 1)
    return {int(e): float(totals[e]) for e in np.unique(episode)}


def returns_by_source(path: str | os.PathLike) -> dict[str, list[float]]:
    """The returns of each action source's episodes (random poses have none)."""
    path = Path(path)
    with schema.open_checked(path) as file, schema.reading(path):
        c = columns.read(file, path)
        names = list(schema.read_attributes(file)["sources"])
    episode, source = c["episode"], c["source"]
    totals = episode_returns(path)
    return {
        name: [totals[e] for e in np.unique(episode[source == index])]
        for index, name in enumerate(names)
        if name.startswith(ACTION_SOURCES) and np.any(source == index)
    }


def returns_summary(path: str | os.PathLike) -> dict[str, float | int] | None:
    """Episodes, mean and std of the returns of a file's action episodes; None where it has none."""
    values = [v for returns in returns_by_source(path).values() for v in returns]
    if not values:
        return None
    return {"episodes": len(values), "mean": round(float(np.mean(values)), 2), "std": round(float(np.std(values)), 2)}


class Episodes(Sequence[Episode]):
    """The episodes of a file's ``split`` ("train", "test" or "all"), each built when read.

    ``observations``: which of joints, true_kp, learned_kp, pixels (default all four), made by
    the newest versions of the file's domain and background's tasks (``task_ids`` says which).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        split: str = "all",
        observations: Sequence[str] = aligned.OBSERVATIONS,
    ) -> None:
        self.path = Path(path)
        self.frames = KeypointFrames(self.path, "all")
        info = self.frames.info()
        self._check_sources(info["sources"])
        self.sources = list(info["sources"])
        self.task_ids = aligned.member_ids(info["domain"], info["background"], observations)
        self._env: aligned.AlignedEnv | None = None
        with schema.open_checked(self.path) as file:
            self._columns = columns.read(file, self.path)
        if split not in (*schema.SPLITS, "all"):
            raise InvalidArgumentError(f"split {split!r} is not one of {[*schema.SPLITS, 'all']}")
        self.split = split
        self._bounds = self._episode_bounds(split)

    def _check_sources(self, sources: list[str]) -> None:
        steps_of_no_mdp = [s for s in sources if not s.startswith(ACTION_SOURCES)]
        if steps_of_no_mdp:
            raise DatasetError(
                f"{self.path}: source(s) {steps_of_no_mdp} are random poses, not episodes; export or load as "
                "episodes a dataset collected with random or policy:PATH sources"
            )

    def _episode_bounds(self, split: str) -> list[tuple[int, int]]:
        # columns.read has checked that episodes are runs of steps 0, 1, ... numbered in order.
        episode = self._columns["episode"]
        starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
        ends = np.r_[starts[1:], len(episode)]
        bounds = []
        for start, end in zip(starts, ends):
            if end - start < 2:
                raise DatasetError(f"{self.path}: episode {episode[start]} has one frame and no step; {schema.FIX}")
            if split == "all" or self._columns["split"][start] == schema.SPLITS[split]:
                bounds.append((int(start), int(end)))
        return bounds

    @property
    def env(self) -> aligned.AlignedEnv:
        """The aligned env whose providers make the observations (built on first use)."""
        if self._env is None:
            self._env = aligned.AlignedEnv(self.task_ids, render_mode=None)
            if self._env.base.physics.model.nq != self._columns["qpos"].shape[1]:
                raise DatasetError(f"{self.path}: its states do not fit {self.task_ids[0]}'s model")
        return self._env

    @property
    def observation_keys(self) -> list[str]:
        """The Dict keys of the observations, in order (``joints``, ``true_kp``, ...)."""
        return [aligned.observation_key(registry.spec(task_id).observation) for task_id in self.task_ids]

    @property
    def episode_steps(self) -> list[int]:
        """T, the steps of each episode, in order."""
        return [end - start - 1 for start, end in self._bounds]

    @property
    def episode_splits(self) -> list[tuple[int, str]]:
        """Each episode's number in the file and its split ("train" or "test"), in order."""
        names = {code: name for name, code in schema.SPLITS.items()}
        return [(int(self._columns["episode"][s]), names[int(self._columns["split"][s])]) for s, _ in self._bounds]

    @property
    def rows(self) -> int:
        """The split's rows: T + 1 for each episode of T steps."""
        return sum(end - start for start, end in self._bounds)

    def __len__(self) -> int:
        return len(self._bounds)

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        if not -len(self) <= index < len(self):
            raise IndexError(f"episode {index} out of range for {len(self)} episodes")
        return self._episode(*self._bounds[index % len(self)])

    def __iter__(self) -> Iterator[Episode]:
        for start, end in self._bounds:
            yield self._episode(start, end)

    def _episode(self, start: int, end: int) -> Episode:
        c = self._columns
        rows = range(start, end)
        needs_frames = any(p.needs_frame for p in self.env.providers.values())
        observations: dict[str, list[np.ndarray]] = {key: [] for key in self.env.providers}
        for first in range(start, end, DETECTOR_BATCH):
            batch = range(first, min(first + DETECTOR_BATCH, end))
            views = [
                StepView(
                    np.concatenate((c["qpos"][row], c["qvel"][row])),
                    c["keypoints_3d"][row].astype(np.float64),
                    self.frames.frame(row) if needs_frames else None,
                )
                for row in batch
            ]
            for key, values in self.env.observe_batch(views).items():
                observations[key].append(values)
        steps = end - start - 1
        truncations = np.zeros(steps, bool)
        truncations[-1] = True
        return Episode(
            id=int(c["episode"][start]),
            source=self.sources[int(c["source"][start])],
            texture=c["texture"][start].decode(),
            observations={key: np.concatenate(parts) for key, parts in observations.items()},
            actions=c["actions"][start : end - 1].copy(),
            rewards=c["rewards"][start + 1 : end].copy(),
            terminations=np.zeros(steps, bool),
            truncations=truncations,
            infos={"keypoints_2d": c["keypoints_2d"][rows].copy(), "step": c["step"][rows].copy()},
        )

    def close(self) -> None:
        """Closes the file and the env that made the observations."""
        self.frames.close()
        if self._env is not None:
            self._env.close()
            self._env = None
