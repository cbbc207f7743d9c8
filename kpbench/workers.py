"""The two ends of an async vector env's worker processes: what a worker runs (``worker_main``,
a ``Group`` of envs writing into shared ``Buffers``), and the caller's end of each (``Worker``:
a reply within a deadline, or a ``WorkerError`` naming the worker and how it ended)."""

from __future__ import annotations

import contextlib
import ctypes
import math
import multiprocessing as mp
import os
import signal
import sys
import time
from typing import Any

import numpy as np

from kpbench import errors
from kpbench.env import make

INFO_KEYS = ("keypoints_2d", "keypoints_3d", "state")
# Replies and the next command usually follow within a fraction of a millisecond; waking a process
# that went to sleep on its pipe costs that much again on a VM. So both sides poll briefly first.
SPIN_SECONDS = 0.002
# How long the caller waits for a worker's reply before calling it stopped or hung. A step takes
# milliseconds (a learned-kp group's detector batch about 10 ms), so a minute is far above a slow
# step on a loaded machine; making the envs imports torch and exports a detector, hence more.
TIMEOUT_VARIABLE = "KPBENCH_WORKER_TIMEOUT"
DEFAULT_TIMEOUT = 60.0
START_TIMEOUT = 600.0
CLOSE_TIMEOUT = 10.0  # closing is releasing GL contexts; a worker still busy after this is ended
LOST = (EOFError, BrokenPipeError, ConnectionResetError)  # what a pipe raises when its other end died


def receive(pipe):
    """The next message on ``pipe``, polled briefly before blocking (a wake-up costs as much as a reply)."""
    deadline = time.perf_counter() + SPIN_SECONDS
    while not pipe.poll(0) and time.perf_counter() < deadline:
        pass
    return pipe.recv()


def worker_timeout(timeout: float | None = None) -> float:
    """Seconds an async worker may take to answer: ``timeout``, else ``$KPBENCH_WORKER_TIMEOUT``,
    else ``DEFAULT_TIMEOUT``; ``math.inf`` waits forever."""
    name = "timeout"
    if timeout is None:
        name, timeout = TIMEOUT_VARIABLE, os.environ.get(TIMEOUT_VARIABLE) or DEFAULT_TIMEOUT
        with contextlib.suppress(ValueError):
            timeout = float(timeout)
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout > 0:
        raise errors.InvalidArgumentError(
            f"{name} {timeout!r} is not a positive number of seconds: use e.g. 120 (math.inf waits forever)"
        )
    return float(timeout)


class Buffers:
    """Fixed-shape arrays in shared memory, one row per env."""

    def __init__(self, context: mp.context.BaseContext, shapes: dict[str, tuple[tuple[int, ...], np.dtype]]) -> None:
        self.shapes = shapes
        self.raw = {
            key: context.RawArray(ctypes.c_byte, int(np.prod(shape)) * np.dtype(dtype).itemsize or 1)
            for key, (shape, dtype) in shapes.items()
        }
        self.attach()

    def attach(self) -> None:
        """Maps the shared arrays into this process (after unpickling in a worker)."""
        self.arrays = {
            key: np.frombuffer(self.raw[key], dtype=dtype, count=int(np.prod(shape))).reshape(shape)
            for key, (shape, dtype) in self.shapes.items()
        }

    def __getstate__(self) -> dict:
        return {"shapes": self.shapes, "raw": self.raw}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.attach()


class Group:
    """Some of the envs, stepped one after another by one process, writing into the buffers."""

    def __init__(self, task_id: str, kwargs: dict, indices: list[int], buffers: Buffers, same_step: bool) -> None:
        self.indices = indices
        self.arrays = buffers.arrays
        self.envs = [make(task_id, **kwargs) for _ in indices]
        self.autoreset = [False] * len(indices)
        self.same_step = same_step

    def _publish(self, index: int, observation, info: dict, reward: float, terminated: bool, truncated: bool) -> str:
        arrays = self.arrays
        arrays["observations"][index] = observation
        arrays["rewards"][index] = reward
        arrays["terminated"][index] = terminated
        arrays["truncated"][index] = truncated
        for key in INFO_KEYS:
            arrays[key][index] = info[key]
        return info["texture"]

    def step(self) -> list[str]:
        """Steps every env of the group with its row of the shared actions; returns their texture ids."""
        outcomes, finals = [], []
        for slot, env in enumerate(self.envs):
            if self.autoreset[slot]:  # NEXT_STEP: the step after an episode's end resets it
                view, info = env.reset_view()
                outcomes.append((view, info, 0.0, False, False))
                self.autoreset[slot] = False
                continue
            view, reward, terminated, truncated, info = env.step_view(self.arrays["actions"][self.indices[slot]])
            if (terminated or truncated) and self.same_step:  # SAME_STEP: reset now, keep the last view
                finals.append((slot, view))
                view, info = env.reset_view()
            else:
                self.autoreset[slot] = terminated or truncated
            outcomes.append((view, info, reward, terminated, truncated))
        return self._publish_all(outcomes, finals)

    def reset(self, arguments: list[tuple[int | None, dict | None]]) -> list[str]:
        """Resets every env of the group with its (seed, options); returns their texture ids."""
        outcomes = []
        for slot, (index, env) in enumerate(zip(self.indices, self.envs)):
            seed, options = arguments[index]
            view, info = env.reset_view(seed=seed, options=options)
            outcomes.append((view, info, 0.0, False, False))
            self.autoreset[slot] = False
        return self._publish_all(outcomes)

    def _publish_all(self, outcomes: list[tuple], finals: list[tuple[int, Any]] = ()) -> list[str]:
        """Observations of the whole group in one provider call (one detector batch), then out;
        ``finals``: (slot, view) of episodes that ended and were reset within this step."""
        observations = self.envs[0].observe_batch([view for view, *_ in outcomes] + [view for _, view in finals])
        for (slot, _), observation in zip(finals, observations[len(outcomes) :]):
            self.arrays["final_observations"][self.indices[slot]] = observation
        return [
            self._publish(index, observation, info, reward, terminated, truncated)
            for index, observation, (_, info, reward, terminated, truncated) in zip(
                self.indices, observations, outcomes
            )
        ]

    def call(self, name: str, args: tuple, kwargs: dict) -> list:
        """Each env's attribute ``name``, called with ``args`` and ``kwargs`` if it is callable."""
        results = []
        for env in self.envs:
            attribute = getattr(env, name)
            results.append(attribute(*args, **kwargs) if callable(attribute) else attribute)
        return results

    def close(self) -> None:
        """Closes every env of the group."""
        for env in self.envs:
            env.close()


def one_thread_per_worker() -> None:
    """A worker is one core's share of the envs; a detector's intra-op threads in it would only
    contend with the other processes."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def worker_main(task_id: str, kwargs: dict, indices: list[int], buffers: Buffers, same_step: bool, pipe) -> None:
    """A worker process: answers the caller's commands on ``pipe`` until told to close or the caller is gone."""
    group = None
    with contextlib.suppress(*LOST):  # the caller is gone: nobody is left to answer
        while True:
            command, argument = receive(pipe)
            try:
                if command == "make":
                    group = Group(task_id, kwargs, indices, buffers, same_step)
                    one_thread_per_worker()
                    reply = None
                elif command == "close":
                    if group is not None:
                        group.close()
                    pipe.send(("ok", None))
                    return
                else:
                    reply = getattr(group, command)(*argument)
                pipe.send(("ok", reply))
            except Exception as error:  # sent back whole so that the caller sees the worker's message
                pipe.send(("error", (type(error).__name__, str(error))))


class Worker:
    """The caller's end of one worker process: a reply within a deadline, or a ``WorkerError``
    naming the worker, whether it died (its exit code) or stopped answering."""

    def __init__(self, number: int, task_id: str, process: mp.process.BaseProcess, pipe) -> None:
        self.number, self.task_id, self.process, self.pipe = number, task_id, process, pipe

    def __str__(self) -> str:
        return f"{self.task_id} worker {self.number} (pid {self.process.pid})"

    def send(self, message: tuple) -> None:
        """Sends ``message``; raises ``WorkerError`` if the worker is gone."""
        try:
            self.pipe.send(message)
        except LOST:
            raise self.died() from None

    def receive(self, command: str, deadline: float, seconds: float) -> tuple[str, Any]:
        """The worker's reply to ``command``, waited for until ``deadline`` (``time.monotonic``);
        raises ``WorkerError`` if the worker died or did not answer within ``seconds``."""
        spin = time.perf_counter() + SPIN_SECONDS
        try:
            while not self.pipe.poll(0) and time.perf_counter() < spin:
                pass
            remaining = deadline - time.monotonic()
            if not self.pipe.poll(None if math.isinf(remaining) else max(remaining, 0.0)):
                raise errors.WorkerError(
                    f"{self} did not answer {command!r} within {seconds:g} s (stopped or hung): close the vector "
                    f"env and make a new one; if its steps are this slow, raise make_vec(..., timeout=) or "
                    f"${TIMEOUT_VARIABLE}"
                )
            return self.pipe.recv()
        except LOST:
            raise self.died() from None

    def died(self) -> errors.WorkerError:
        """The error of a worker whose pipe broke, with its exit code."""
        self.process.join(timeout=1)  # the exit code is known once the process is reaped
        code, hint = self.process.exitcode, ""
        if code is None:
            how = "closed its pipe but still runs"
        elif code < 0:
            name = signal.Signals(-code).name if -code in signal.valid_signals() else f"signal {-code}"
            how = f"was killed by {name} (exit code {code})"
            hint = " (a SIGKILL nobody sent is usually the out-of-memory killer)" if code == -signal.SIGKILL else ""
        else:
            how = f"exited with code {code}"
        return errors.WorkerError(f"{self} {how}: the vector env cannot go on; close it and make a new one{hint}")

    def end(self, deadline: float) -> None:
        """Waits for the worker to exit until ``deadline``, then terminates it, then kills it (a
        stopped process acts on SIGKILL only); closes the pipe."""
        self.process.join(max(deadline - time.monotonic(), 0.0))
        for stop in (self.process.terminate, self.process.kill):
            if self.process.exitcode is not None:
                break
            stop()
            self.process.join(1)
        self.pipe.close()
