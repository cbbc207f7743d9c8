"""``kpbench data collect``: frames, true keypoints and state from a task into one HDF5 file.

The frames are split into a fixed number of shards (so the result never depends on how many
cores a machine has); shards are collected in parallel worker processes, each into its own
temporary file, then merged chunk by chunk without recompressing, checked, and moved into place.
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import os
import select
import threading
import time
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from tqdm import tqdm

from kpbench import registry, software
from kpbench.datasets import chunks, columns, schema, sources
from kpbench.env import make
from kpbench.errors import InvalidArgumentError
from kpbench.fileio import atomic_path, process_alive, remove_stale_temporaries, room_checked
from kpbench.lazy import lazy_module
from kpbench.version import __version__

h5py = lazy_module("h5py")  # executed on first use: importing this module stays cheap

TEST_FRACTION = 0.1
LOG = logging.getLogger(__name__)
_progress = None  # a shared frame counter, set in each worker


@dataclasses.dataclass(frozen=True)
class Plan:
    """Everything that determines a collection; ``command`` reproduces it.

    ``episode_steps`` counts frames: an episode of T steps is T + 1 frames (1001 for a whole
    1000-step episode). ``frames`` are split over shards and sources and cut into episodes of
    ``episode_steps``, the last of each share shorter where they do not divide; a plan of
    ``episodes`` (``Plan.of_episodes``, ``--episodes N``) splits whole episodes instead, so that
    every episode has ``episode_steps`` frames.
    """

    task_id: str
    frames: int
    sources: tuple[str, ...]
    seed: int
    episode_steps: int = 250
    shards: int = 2
    noise: float = 0.3
    episodes: int | None = None

    @classmethod
    def of_episodes(
        cls,
        task_id: str,
        episodes: int,
        sources: tuple[str, ...],
        seed: int,
        episode_steps: int | None = None,
        shards: int = 2,
        noise: float = 0.3,
    ) -> Plan:
        """``episodes`` whole episodes of ``episode_steps`` frames each (default: the task's whole
        episode, its steps + 1)."""
        episode_steps = episode_steps or registry.spec(task_id).episode_steps + 1
        if not isinstance(episodes, int) or episodes < 1:
            raise InvalidArgumentError(f"--episodes must be a positive integer, got {episodes!r}")
        return cls(task_id, episodes * episode_steps, sources, seed, episode_steps, shards, noise, episodes)

    def __post_init__(self) -> None:
        if self.frames < 1 or self.episode_steps < 2 or self.shards < 1:
            raise InvalidArgumentError("--frames must be >= 1, --episode-steps >= 2 and --shards >= 1")
        if self.episodes is not None and self.frames != self.episodes * self.episode_steps:
            raise InvalidArgumentError(
                f"{self.episodes} episodes of {self.episode_steps} frames are "
                f"{self.episodes * self.episode_steps} frames, not {self.frames}"
            )
        if not self.sources:
            raise InvalidArgumentError("give at least one --source")
        for source in self.sources:
            sources.parse(source, self.noise)  # refuses bad sources before any work starts
        task = registry.spec(self.task_id)
        if self.episode_steps > task.episode_steps + 1:
            raise InvalidArgumentError(
                f"--episode-steps {self.episode_steps}: {task.id}'s episodes are {task.episode_steps} steps, "
                f"at most {task.episode_steps + 1} frames"
            )
        object.__setattr__(self, "task_id", task.id)  # canonical, versioned
        object.__setattr__(self, "sources", tuple(self.sources))

    @property
    def command(self) -> str:
        """The ``kpbench data collect`` command that reproduces this plan."""
        size = f"--frames {self.frames}" if self.episodes is None else f"--episodes {self.episodes}"
        parts = ["kpbench data collect", self.task_id, size]
        parts += [f"--source {s}" for s in self.sources]
        parts += [f"--seed {self.seed}", f"--episode-steps {self.episode_steps}", f"--shards {self.shards}"]
        if any(s.startswith("policy:") for s in self.sources):
            parts.append(f"--noise {self.noise}")
        return " ".join([*parts, "--out FILE.h5"])

    def shard_jobs(self) -> list[list[tuple[int, int]]]:
        """Per shard, per source: (source index, frames); whole episodes for a plan of ``episodes``
        (shards left without one are dropped)."""
        if self.episodes is not None:
            jobs = [
                [(i, n * self.episode_steps) for i, n in enumerate(_split(shard, len(self.sources))) if n > 0]
                for shard in _split(self.episodes, self.shards)
            ]
            return [job for job in jobs if job]
        return [
            [(i, n) for i, n in enumerate(_split(shard_frames, len(self.sources))) if n > 0]
            for shard_frames in _split(self.frames, self.shards)
        ]


def _split(total: int, parts: int) -> list[int]:
    return [total // parts + (1 if i < total % parts else 0) for i in range(parts)]


def _exit_with(caller: int) -> None:
    """Ends this process (``os._exit``) the moment process ``caller`` has exited; never returns."""
    try:
        watch = os.pidfd_open(caller)  # Linux 5.3+: readable once the process has exited
    except (AttributeError, OSError):  # elsewhere, or already gone
        while process_alive(caller):
            time.sleep(0.5)
    else:
        select.select([watch], [], [])
    os._exit(1)


def _init_worker(counter, caller: int) -> None:
    global _progress
    _progress = counter
    # A worker's parent is the forkserver, which lives as long as any worker holds its "alive"
    # pipe, as every worker does: PR_SET_PDEATHSIG would never fire, and a SIGKILLed collection
    # would leave its workers writing shards until they were done. So watch the caller itself.
    threading.Thread(target=_exit_with, args=(caller,), daemon=True, name="exit-with-caller").start()


def _dims(env, task_id: str) -> schema.Dims:
    """The sizes of ``task_id``'s files: its render settings', its model's and its robot's."""
    render = registry.spec(task_id).render
    (actions,) = env.action_space.shape
    model = env.physics.model
    return schema.Dims(render.height, render.width, env.robot.num_keypoints, model.nq, model.nv, actions)


def _row(frame: sources.Frame, robot, episode: int, step: int, source_index: int) -> dict[str, object]:
    """One frame's value of each field stored whole (the merge decides ``split``)."""
    info, state = frame.info, frame.info["state"]
    return {
        "keypoints_2d": info["keypoints_2d"],
        "keypoints_3d": info["keypoints_3d"],
        "camera_matrix": frame.camera_matrix,
        "qpos": state[: robot.velocity_slice.start],
        "qvel": state[robot.velocity_slice],
        "actions": frame.action,
        "rewards": frame.reward,
        "episode": episode,
        "step": step,
        "split": 0,
        "source": source_index,
        "texture": info["texture"].encode(),
    }


def _collect_shard(
    plan: Plan, shard: int, jobs: list[tuple[int, int]], path: str, policy_files: Mapping[str, str] | None = None
) -> str:
    env = make(plan.task_id)
    total = sum(n for _, n in jobs)
    file = schema.create(path, total, _dims(env, plan.task_id))
    frames_field = schema.FIELDS["frames"]
    columns = {name: [] for name, field in schema.FIELDS.items() if field.deflate is None}
    row, episode = 0, 0
    frames_out = file[frames_field.name]
    origin = (0,) * len(frames_field.shape)
    with file:
        for source_index, count in jobs:
            source = sources.parse(plan.sources[source_index], plan.noise, policy_files)
            rng = np.random.default_rng([plan.seed, shard, source_index])
            lengths = [plan.episode_steps] * (count // plan.episode_steps)
            lengths += [count % plan.episode_steps] if count % plan.episode_steps else []
            for length in lengths:
                (frames,) = source.episodes(env, rng, 1, length)
                for step, frame in enumerate(frames):
                    if frame.frame.shape != frames_out.shape[1:]:  # a direct chunk write would not notice
                        raise RuntimeError(
                            f"{plan.task_id}: frame of shape {frame.frame.shape}, not {frames_out.shape[1:]}"
                        )
                    # Deflated here and written as the chunk itself: h5py's per-write overhead
                    # and chunk cache cost more than the compression.
                    chunk = zlib.compress(np.ascontiguousarray(frame.frame).tobytes(), frames_field.deflate)
                    frames_out.id.write_direct_chunk((row, *origin), chunk)
                    values = _row(frame, env.robot, episode, step, source_index)
                    for name, column in columns.items():
                        column.append(values[name])
                    row += 1
                    if _progress is not None:
                        with _progress.get_lock():
                            _progress.value += 1
                episode += 1
        for name, column in columns.items():
            file[name][...] = np.asarray(column, dtype=file[name].dtype)
    env.close()
    return path


def _merge(plan: Plan, shard_paths: list[str], out: Path) -> None:
    task = registry.spec(plan.task_id)
    shards = [h5py.File(p, "r") for p in shard_paths]
    try:
        total = sum(s["frames"].shape[0] for s in shards)
        chunked = [name for name, field in schema.FIELDS.items() if field.deflate is not None]
        arrays = {name: np.concatenate([s[name][()] for s in shards]) for name in schema.FIELDS if name not in chunked}
        offsets = np.cumsum([0] + [int(s["episode"][-1]) + 1 for s in shards[:-1]])
        arrays["episode"] = np.concatenate([s["episode"][()] + o for s, o in zip(shards, offsets)]).astype(np.int32)
        test = _test_episodes(arrays["episode"], arrays["source"], plan.seed)
        arrays["split"] = np.isin(arrays["episode"], test).astype(np.uint8)
        with schema.create(out, total, schema.file_dims(shards[0], shard_paths[0])) as file:
            for name in chunked:
                _copy_chunks([shard[name] for shard in shards], file[name])
            for name, array in arrays.items():
                file[name][...] = array
            env = make(plan.task_id)
            schema.write_attributes(
                file,
                {
                    "schema_version": schema.SCHEMA_VERSION,
                    "kpbench_version": __version__,
                    "task_id": task.id,
                    "task_version": task.version,
                    "domain": task.domain,
                    "background": task.background,
                    "render_settings": dataclasses.asdict(task.render),
                    "camera_intrinsic": env.robot.intrinsic,
                    "keypoint_names": list(env.robot.keypoint_names),
                    "sources": list(plan.sources),
                    "seed": plan.seed,
                    "frames": total,
                    "episodes": int(arrays["episode"].max()) + 1,
                    "test_episodes": test,
                    "command": plan.command,
                    "plan": dataclasses.asdict(plan),
                    "state_sha256": schema.state_digest(arrays),
                    "software": software.versions(),
                },
            )
            env.close()
    finally:
        for shard in shards:
            shard.close()


def _copy_chunks(parts: list[h5py.Dataset], out: h5py.Dataset) -> None:
    """Copies the one-row chunks of ``parts``, one after the other, into ``out`` as they are
    (compressed)."""
    row, origin = 0, (0,) * (len(out.shape) - 1)
    for part in parts:
        for i in range(part.shape[0]):
            mask, chunk = part.id.read_direct_chunk((i, *origin))
            out.id.write_direct_chunk((row, *origin), chunk, mask)
            row += 1


def _test_episodes(episodes: np.ndarray, source: np.ndarray, seed: int) -> np.ndarray:
    """About TEST_FRACTION of each source's episodes (at least one), drawn from ``seed``."""
    rng = np.random.default_rng([seed, 7])
    chosen = []
    for s in np.unique(source):
        candidates = np.unique(episodes[source == s])
        count = max(1, round(TEST_FRACTION * len(candidates))) if len(candidates) > 1 else 0
        chosen.extend(rng.choice(candidates, count, replace=False).tolist())
    return np.array(sorted(chosen), dtype=np.int64)


def _verifier(expected_state_sha256: str | None):
    def verify(path: Path) -> None:
        with schema.open_checked(path) as file:
            columns.read(file, path, digest=True)
            if expected_state_sha256 and file.attrs["state_sha256"] != expected_state_sha256:
                raise schema.DatasetError(
                    f"{path}: this collection's keypoints and states differ from the catalogue's "
                    f"(state_sha256 {file.attrs['state_sha256'][:12]}… vs {expected_state_sha256[:12]}…): "
                    "another kpbench, dm_control or MuJoCo version?"
                )
        chunks.verify_frames(path)  # about 5% of the collection's time

    return verify


def clean_folder(out: str | os.PathLike) -> None:
    """Removes the temporaries that killed kpbench processes left in ``out``'s folder (for any
    file), with a notice for each; returns nothing."""
    for stale in remove_stale_temporaries(out):
        LOG.warning("removed %s, left by a kpbench process that was killed", stale)


def collect(
    plan: Plan,
    out: str | os.PathLike,
    processes: int | None = None,
    progress: bool = True,
    expected_state_sha256: str | None = None,
    policy_files: Mapping[str, str | os.PathLike] | None = None,
) -> Path:
    """Collects ``plan`` into ``out``; returns the path. Uses up to one process per core. The
    file appears at ``out`` only once it passed its checks (and matched
    ``expected_state_sha256``, if given). ``policy_files``: policy path as the plan names it ->
    the file to read it from (``catalogue.Entry.policy_files``: the shipped policies); the plan,
    and so the file, still names the policy by its own path."""
    out = Path(out)
    policy_files = {name: str(Path(file).resolve()) for name, file in (policy_files or {}).items()}
    for spec in plan.sources:
        sources.parse(spec, plan.noise, policy_files).check()
    clean_folder(out)
    jobs = plan.shard_jobs()
    processes = max(1, min(len(jobs), processes or os.cpu_count() or 1))
    with atomic_path(out, verify=_verifier(expected_state_sha256)) as temporary:
        shard_paths = [f"{temporary.with_suffix('')}.shard{i}.tmp{out.suffix}" for i in range(len(jobs))]
        context = mp.get_context("forkserver")
        counter = context.Value("q", 0)
        bar = tqdm(
            total=plan.frames, desc=f"collect {registry.spec(plan.task_id).id}", unit="frame", disable=not progress
        )
        try:
            # A full disk or a size limit, in a worker or in the merge: one line, with an estimate
            # made before the shards are removed.
            with room_checked(out, needed=lambda: _space_needed(plan, shard_paths, counter.value)):
                with context.Pool(processes, initializer=_init_worker, initargs=(counter, os.getpid())) as pool:
                    pending = [
                        pool.apply_async(_collect_shard, (plan, i, job, p, policy_files))
                        for i, (job, p) in enumerate(zip(jobs, shard_paths))
                    ]
                    while not all(r.ready() for r in pending):
                        time.sleep(0.2)
                        bar.update(counter.value - bar.n)
                    for result in pending:
                        result.get()  # raises a worker's error here
                bar.update(counter.value - bar.n)
                _merge(plan, shard_paths, temporary)
        finally:
            bar.close()
            for path in shard_paths:
                Path(path).unlink(missing_ok=True)
    return out


def _space_needed(plan: Plan, shard_paths: list[str], done: int) -> int | None:
    """About the space a collection needs, from the shards written so far: their size at the
    end, twice (the merged file is written while the shards are still there)."""
    written = sum(os.stat(path).st_size for path in shard_paths if os.path.exists(path))
    return 2 * written * plan.frames // done if written and done else None
