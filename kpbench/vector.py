"""Vector envs. ``"sync"`` is Gymnasium's SyncVectorEnv; ``"async"`` is ``ProcessVectorEnv``: the
envs split into one group per core, the caller stepping the first group and worker processes the
others, everything exchanged through shared memory.

Why not Gymnasium's AsyncVectorEnv: it pickles every ``info`` through a pipe, merges infos key by
key in Python, and leaves the calling process idle while every env waits on a process wake-up.
For 128x128 pixels on this 2-core machine that held two envs to about 1.1x one env. Here the
caller steps its own share of the envs, and only a short message crosses each pipe per step.
"""

from __future__ import annotations

import builtins
import contextlib
import functools
import multiprocessing as mp
import os
import re
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from kpbench import errors, registry
from kpbench.actions import check_action
from kpbench.env import make
from kpbench.workers import (
    CLOSE_TIMEOUT,
    INFO_KEYS,
    LOST,
    START_TIMEOUT,
    Buffers,
    Group,
    Worker,
    worker_main,
    worker_timeout,
)

VECTORIZATIONS = ("sync", "async")
AUTORESET_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
START_METHOD = "forkserver"  # workers inherit no GL, thread or torch state from the caller
_MAIN_GUARD = re.compile(r"""__name__\s*==\s*['"]__main__['"]|['"]__main__['"]\s*==\s*__name__""")


def _check_main_guard() -> None:
    """Refuses to start workers from a script without an ``if __name__ == "__main__":`` guard.

    Each worker process imports the caller's main script (forkserver does, like spawn): unguarded,
    the script runs again in the worker, makes the vector env again, and multiprocessing stops
    the worker with "An attempt has been made to start a new process before the current process
    has finished its bootstrapping phase", which the caller only saw as "worker 1 exited with code
    1". Named here before any worker starts, and in a worker that got that far all the same."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    inheriting = getattr(mp.current_process(), "_inheriting", False)  # a worker importing the script
    try:
        unguarded = bool(path) and not _MAIN_GUARD.search(open(path, encoding="utf-8", errors="replace").read())
    except OSError:  # no readable script (python -c, a notebook, an embedded interpreter): nothing to check
        unguarded = False
    if inheriting or unguarded:
        raise errors.InvalidArgumentError(
            f"vectorization='async' started from {path}, which has no `if __name__ == \"__main__\":` guard: "
            "its worker processes import that script and would run it again; put the code that makes the "
            "vector env (and what runs it) under the guard, or use vectorization='sync'"
        )


def make_vec(
    task_id: str,
    num_envs: int,
    vectorization: str = "sync",
    autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
    timeout: float | None = None,
    **kwargs: Any,
) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``task_id``. ``reset(seed=s)`` seeds copy i with ``s + i``, so copy i
    starts exactly as ``make(task_id).reset(seed=s + i)`` does. Both kinds autoreset on the step
    after an episode ends (Gymnasium's ``NEXT_STEP`` mode), or with ``autoreset_mode="same_step"``
    within the step that ends it, the last observation then in ``infos["final_obs"]`` (what
    rsl-rl and most PPO code expect). ``"async"`` spreads the copies over one
    process per core: use it for pixels, where rendering dominates, and for walker's heavier
    physics; for cheetah's joints and true-kp one process is faster than paying inter-process
    latency on a 50-microsecond step.

    ``timeout`` (``"async"`` only): seconds a worker may take to answer a step, reset or call
    (default ``$KPBENCH_WORKER_TIMEOUT``, else 60; making the envs may take up to 600) before it
    counts as stopped or hung; a worker that dies or stops answering raises
    ``kpbench.errors.WorkerError`` naming it, and ``close()`` ends workers that do not answer."""
    task = registry.spec(task_id)
    if vectorization not in VECTORIZATIONS:
        raise errors.InvalidArgumentError(f"vectorization {vectorization!r} is not one of {VECTORIZATIONS}")
    if not isinstance(num_envs, int) or num_envs < 1:
        raise errors.InvalidArgumentError(f"num_envs must be a positive integer, got {num_envs!r}")
    autoreset_mode = _autoreset_mode(autoreset_mode)
    timeout = worker_timeout(timeout)
    if vectorization == "sync":
        envs = gym.vector.SyncVectorEnv(
            [functools.partial(make, task.id, **kwargs) for _ in range(num_envs)], autoreset_mode=autoreset_mode
        )
        envs.metadata["autoreset_mode"] = autoreset_mode
        return envs
    return ProcessVectorEnv(task.id, num_envs, autoreset_mode=autoreset_mode, timeout=timeout, **kwargs)


def _autoreset_mode(mode: str | AutoresetMode) -> AutoresetMode:
    """``"next_step"``, ``"same_step"`` or the Gymnasium enum members themselves."""
    if isinstance(mode, AutoresetMode) and mode in AUTORESET_MODES.values():
        return mode
    if isinstance(mode, str) and mode.lower() in AUTORESET_MODES:
        return AUTORESET_MODES[mode.lower()]
    raise errors.InvalidArgumentError(f"autoreset_mode {mode!r} is not one of {list(AUTORESET_MODES)}")


@contextlib.contextmanager
def _one_thread_while_workers_run():
    """The caller's share of a step is one core's too: its torch threads (a detector's) would
    spin on the core a worker is using. Restored at once, so the caller's own torch work (a PPO
    update) keeps its threads."""
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else 1
    if threads > 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if threads > 1:
            torch.set_num_threads(threads)


class ProcessVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` kpbench envs split into one group per core: the calling process steps the first
    group itself while worker processes step the others, all writing into shared memory.

    Stepping a group in the caller keeps every core busy and takes one process wake-up off each
    step's critical path, which on this 2-core VM is worth about 25% for pixels.

    A worker that dies or does not answer within ``timeout`` seconds (see ``make_vec``) raises
    ``kpbench.errors.WorkerError``, then and on every later call: the envs are out of step.
    """

    def __init__(
        self,
        task_id: str,
        num_envs: int,
        processes: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        timeout: float | None = None,
        **kwargs: Any,
    ) -> None:
        # set first: a VectorEnv closes itself when collected (Gymnasium 1.1 even when __init__
        # raised), and close_extras must then find nothing to close rather than fail
        self._local, self._workers, self._timeout = None, [], CLOSE_TIMEOUT
        self._timeout = worker_timeout(timeout)
        _check_main_guard()
        probe = make(task_id, **kwargs)  # spaces and buffer sizes
        self.task_spec = probe.task_spec
        self.num_envs = num_envs
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        self.metadata = {**probe.metadata, "autoreset_mode": self.autoreset_mode}
        self.render_mode = probe.render_mode
        _, info = probe.reset(seed=0)
        probe.close()

        n, obs = num_envs, self.single_observation_space
        shapes = {
            "actions": ((n, *self.single_action_space.shape), np.float32),
            "observations": ((n, *obs.shape), obs.dtype),
            "final_observations": ((n, *obs.shape), obs.dtype),
            "rewards": ((n,), np.float64),
            "terminated": ((n,), np.bool_),
            "truncated": ((n,), np.bool_),
            **{key: ((n, *info[key].shape), info[key].dtype) for key in INFO_KEYS},
        }
        processes = min(n, processes or os.cpu_count() or 1)
        groups = [list(map(int, g)) for g in np.array_split(np.arange(n), processes)]
        context = mp.get_context(START_METHOD)
        self._buffers = Buffers(context, shapes)
        self._textures = np.full(n, info["texture"], dtype=object)
        self._order = [i for g in groups[1:] for i in g]  # envs in the order workers report them
        self._workers: list[Worker] = []
        self._local: Group | None = None
        self._broken: str | None = None  # the WorkerError that made these envs unusable
        self.closed = False
        try:
            for number, indices in enumerate(groups[1:], start=1):
                parent, child = context.Pipe()
                process = context.Process(
                    target=worker_main,
                    args=(self.task_spec.id, kwargs, indices, self._buffers, same_step, child),
                    daemon=True,
                    name=f"kpbench-{self.task_spec.id}-{indices[0]}",
                )
                process.start()
                child.close()
                self._workers.append(Worker(number, self.task_spec.id, process, parent))
            for worker in self._workers:
                worker.send(("make", None))
            self._local = Group(self.task_spec.id, kwargs, groups[0], self._buffers, same_step)
            self._gather("make", max(self._timeout, START_TIMEOUT))
        except BaseException:  # no worker outlives an env that was never returned
            self.close()
            raise

    # -- VectorEnv API -------------------------------------------------------------------------

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else seed
        seeds = [None] * self.num_envs if seeds is None else list(seeds)
        if len(seeds) != self.num_envs:
            raise errors.InvalidArgumentError(f"reset got {len(seeds)} seeds for {self.num_envs} envs")
        self._textures[:] = self._run("reset", [(s, options) for s in seeds])
        observations, *_, infos = self._outputs()
        return observations, infos

    def step(self, actions):
        self._buffers.arrays["actions"][:] = check_action(actions, self.action_space.shape, self.task_spec.id)
        self._textures[:] = self._run("step")
        return self._outputs()

    def render(self) -> tuple[np.ndarray, ...] | None:
        return self.call("render")

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Calls (or reads) ``name`` on every sub-env, as Gymnasium's vector envs do."""
        return tuple(self._run("call", name, args, kwargs))

    @property
    def worker_pids(self) -> tuple[int, ...]:
        """Process ids of the workers (the calling process steps the first group itself)."""
        return tuple(worker.process.pid for worker in self._workers)

    def close_extras(self, **kwargs: Any) -> None:
        try:
            if self._local is not None:
                self._local.close()
        finally:
            for worker in self._workers:
                with contextlib.suppress(*LOST, OSError):  # a dead worker is ended below all the same
                    worker.pipe.send(("close", None))
            deadline = time.monotonic() + min(self._timeout, CLOSE_TIMEOUT)
            for worker in self._workers:
                worker.end(deadline)

    # -- internals -----------------------------------------------------------------------------

    def _run(self, command: str, *arguments: Any) -> list:
        """Runs ``command`` on every group, the local one while the workers work; returns the
        per-env replies in env order."""
        if self._broken is not None:
            raise errors.WorkerError(self._broken)
        try:
            for worker in self._workers:
                worker.send((command, arguments))
            try:
                with _one_thread_while_workers_run():
                    local = getattr(self._local, command)(*arguments)
            except Exception:
                self._gather(command, raise_errors=False)  # keep every pipe in step before raising
                raise
            remote = self._gather(command)
        except errors.WorkerError as error:
            self._broken = str(error)
            raise
        replies = [None] * self.num_envs
        for index, reply in zip(self._local.indices + self._order, local + remote):
            replies[index] = reply
        return replies

    def _gather(self, command: str, seconds: float | None = None, raise_errors: bool = True) -> list:
        seconds = self._timeout if seconds is None else seconds
        deadline = time.monotonic() + seconds
        replies, failure = [], None
        for worker in self._workers:
            status, reply = worker.receive(command, deadline, seconds)
            if status == "error":
                failure = failure or reply
            else:
                replies.extend(reply or [])
        if failure is not None and raise_errors:
            kind, message = failure
            error_class = getattr(errors, kind, None) or getattr(builtins, kind, None)
            if not (isinstance(error_class, type) and issubclass(error_class, Exception)):
                error_class, message = RuntimeError, f"{kind}: {message}"
            raise error_class(f"{self.task_spec.id} worker: {message}")
        return replies

    def _outputs(self):
        a = self._buffers.arrays
        infos: dict[str, Any] = {}
        mask = np.ones(self.num_envs, dtype=bool)
        for key in INFO_KEYS:
            infos[key], infos[f"_{key}"] = a[key].copy(), mask
        infos["texture"], infos["_texture"] = self._textures.copy(), mask
        terminated, truncated = a["terminated"].copy(), a["truncated"].copy()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and (ended := terminated | truncated).any():
            infos["final_obs"], infos["_final_obs"] = a["final_observations"].copy(), ended
        return a["observations"].copy(), a["rewards"].copy(), terminated, truncated, infos
