import time
import types

import torch

from kpbench.rl.timed_update import TimedUpdate


def test_the_update_runs_on_the_configured_threads_and_the_caller_gets_its_own_back():
    seen = []
    before = torch.get_num_threads()
    timed = TimedUpdate(lambda: seen.append(torch.get_num_threads()), update_threads=2, rollout_threads=1)
    assert torch.get_num_threads() == 1  # the rollout's
    timed()
    assert seen == [2] and torch.get_num_threads() == 1 and timed.seconds > 0
    timed.restore()
    assert torch.get_num_threads() == before


def test_around_puts_the_timer_in_place_of_the_runner_s_update_and_adds_up_its_seconds():
    before = torch.get_num_threads()
    calls = []

    def update(*args, **kwargs):
        calls.append((args, kwargs))
        time.sleep(0.05)
        return "losses"

    runner = types.SimpleNamespace(alg=types.SimpleNamespace(update=update))
    timed = TimedUpdate.around(runner, {"threads": {"update": 1, "rollout": 1}})
    try:
        assert runner.alg.update is timed and timed.method is update
        assert runner.alg.update(3, key="x") == "losses" and runner.alg.update() == "losses"
        assert calls == [((3,), {"key": "x"}), ((), {})]
        assert 0.1 <= timed.seconds < 5  # both calls counted; loose: a busy machine only adds time
    finally:
        timed.restore()
    assert torch.get_num_threads() == before
