"""The timer around PPO's update that ``kpbench train`` and ``kpbench train-bench`` share: it
splits a run's time into rollout and update, and gives each its configured torch threads."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import torch


class TimedUpdate:
    """Wraps PPO's ``update``: adds up the seconds spent in it, and gives it ``update_threads``
    torch threads while the rollout runs on ``rollout_threads`` (the config's ``threads``).
    ``restore`` gives the caller back the thread count it had."""

    def __init__(self, method: Callable[..., Any], update_threads: int, rollout_threads: int) -> None:
        self.method, self.seconds = method, 0.0
        self.update_threads, self.rollout_threads = update_threads, rollout_threads
        self.caller_threads = torch.get_num_threads()
        torch.set_num_threads(rollout_threads)

    def restore(self) -> None:
        """Sets torch's thread count back to the caller's; returns nothing."""
        torch.set_num_threads(self.caller_threads)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Runs the update on ``update_threads``; returns what it returns."""
        start = time.perf_counter()
        torch.set_num_threads(self.update_threads)
        try:
            return self.method(*args, **kwargs)
        finally:
            torch.set_num_threads(self.rollout_threads)
            self.seconds += time.perf_counter() - start

    @classmethod
    def around(cls, runner, config: dict[str, Any]) -> TimedUpdate:
        """Wraps ``runner``'s PPO update with the thread counts of ``config``; returns the wrapper."""
        threads = config["threads"]
        timed = cls(runner.alg.update, int(threads["update"]), int(threads["rollout"]))
        runner.alg.update = timed
        return timed
