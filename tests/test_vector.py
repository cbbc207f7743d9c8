import contextlib
import math
import os
import signal
import time

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import kpbench
from kpbench.errors import InvalidActionError, InvalidArgumentError, WorkerError
from kpbench.workers import DEFAULT_TIMEOUT, TIMEOUT_VARIABLE, worker_timeout

from conftest import random_actions


@pytest.fixture
def vector():
    made = []

    def factory(task_id, num_envs, vectorization):
        envs = kpbench.make_vec(task_id, num_envs, vectorization)
        made.append(envs)
        return envs

    yield factory
    for envs in made:
        envs.close()


@pytest.mark.parametrize("vectorization", ["sync", "async"])
@pytest.mark.parametrize("task_id", ["walker-joints", "cheetah-pixels-textured"])
def test_first_observations_match_single_envs(task_id, vectorization, vector, make_env):
    envs = vector(task_id, 3, vectorization)
    observations, infos = envs.reset(seed=20)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    for i in range(3):
        single_obs, single_info = make_env(task_id).reset(seed=20 + i)
        np.testing.assert_array_equal(observations[i], single_obs)
        np.testing.assert_array_equal(infos["keypoints_2d"][i], single_info["keypoints_2d"])
        assert infos["texture"][i] == single_info["texture"]


def test_async_steps_like_sync(vector):
    sync, processes = vector("cheetah-pixels", 2, "sync"), vector("cheetah-pixels", 2, "async")
    for envs in (sync, processes):
        envs.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 2, 6)).astype(np.float32)
    for action in actions:
        a, b = sync.step(action), processes.step(action)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        for key in ("keypoints_2d", "keypoints_3d", "state", "texture"):
            np.testing.assert_array_equal(a[4][key], b[4][key])
    frames = processes.render()
    assert len(frames) == 2 and frames[0].shape == (128, 128, 3)


@pytest.mark.parametrize("vectorization", ["sync", "async"])
def test_autoreset_on_the_step_after_truncation(vectorization, vector, make_env):
    envs = vector("cheetah-joints", 2, vectorization)
    envs.reset(seed=0)
    actions = random_actions(1000)
    for step, action in enumerate(actions):
        _, rewards, terminated, truncated, _ = envs.step(np.stack([action, action]))
        assert truncated.all() == (step == 999) and not terminated.any()
    observations, rewards, terminated, truncated, _ = envs.step(np.zeros((2, 6)))
    assert (rewards == 0).all() and not truncated.any()
    single = make_env("cheetah-joints")
    single.reset(seed=0)  # the autoreset continues each env's own seeded stream
    for action in actions:
        single.step(action)
    np.testing.assert_array_equal(observations[0], single.reset()[0])


# the autoreset is the vector env's, whatever the observation: learned-kp (a frame rendered at the
# reset) in the async workers, true-kp (50 times faster) in the sync env
@pytest.mark.parametrize(("vectorization", "task_id"), [("sync", "cheetah-true-kp"), ("async", "cheetah-learned-kp")])
def test_same_step_autoreset_returns_the_reset_observation_and_keeps_the_final_one(vectorization, task_id, make_env):
    envs = kpbench.make_vec(task_id, 2, vectorization, autoreset_mode="same_step")
    try:
        assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        envs.reset(seed=0)
        actions = random_actions(1000)
        for step, action in enumerate(actions):
            observations, _, terminated, truncated, infos = envs.step(np.stack([action, action]))
            assert truncated.all() == (step == 999) and not terminated.any()
            assert ("final_obs" in infos) == (step == 999)
        next_observations, *_ = envs.step(np.stack([actions[0], actions[0]]))
    finally:
        envs.close()
    single = make_env(task_id)
    single.reset(seed=0)
    for action in actions:
        last, *_ = single.step(action)
    np.testing.assert_allclose(np.stack(infos["final_obs"])[0], last, atol=1e-5)
    np.testing.assert_allclose(observations[0], single.reset()[0], atol=1e-5)  # the reset observation
    # and the step after it is a real step, not NEXT_STEP's reset
    np.testing.assert_allclose(next_observations[0], single.step(actions[0])[0], atol=1e-5)


def test_make_vec_refuses_an_unknown_autoreset_mode():
    with pytest.raises(ValueError, match="autoreset_mode 'disabled' is not one of"):
        kpbench.make_vec("walker-joints", 2, autoreset_mode="disabled")


def test_async_refuses_bad_actions_and_reports_worker_errors(vector):
    envs = vector("walker-joints", 2, "async")
    envs.reset(seed=0)
    with pytest.raises(InvalidActionError, match="NaN"):
        envs.step(np.full((2, 6), np.nan))
    with pytest.raises(InvalidActionError, match="shape"):
        envs.step(np.zeros((3, 6)))
    with pytest.raises(InvalidActionError, match="not an array of numbers"):
        envs.step(np.full((2, 6), "x"))
    with pytest.raises(ValueError, match="unknown reset option"):
        envs.reset(options={"nope": 1})
    observations, _ = envs.reset(seed=0)  # still usable after errors
    assert observations.shape == (2, 17)


def test_make_vec_validates_its_arguments():
    with pytest.raises(ValueError, match="vectorization"):
        kpbench.make_vec("walker-joints", 2, "threads")
    with pytest.raises(ValueError, match="num_envs"):
        kpbench.make_vec("walker-joints", 0)


def test_async_close_ends_the_workers():
    envs = kpbench.make_vec("walker-pixels", 2, "async")
    envs.reset(seed=0)
    processes = [worker.process for worker in envs._workers]
    envs.close()
    assert all(not process.is_alive() for process in processes)


def test_a_killed_worker_is_a_worker_error_naming_it_from_the_next_step():
    envs = kpbench.make_vec("walker-joints", 2, "async")
    try:
        envs.reset(seed=0)
        (pid,) = envs.worker_pids
        os.kill(pid, signal.SIGKILL)
        died = rf"walker-joints-v0 worker 1 \(pid {pid}\) was killed by SIGKILL \(exit code -9\): .*make a new one"
        with pytest.raises(WorkerError, match=died):
            envs.step(np.zeros((2, 6)))
        with pytest.raises(WorkerError, match=died):  # and on every later call: the envs are out of step
            envs.reset(seed=0)
    finally:
        envs.close()


def test_a_stopped_worker_times_out_step_and_close():
    envs = kpbench.make_vec("walker-joints", 2, "async", timeout=1.5)
    (pid,) = envs.worker_pids
    try:
        envs.reset(seed=0)
        os.kill(pid, signal.SIGSTOP)
        with pytest.raises(WorkerError, match=rf"worker 1 \(pid {pid}\) did not answer 'step' within 1.5 s"):
            envs.step(np.zeros((2, 6)))
        started = time.monotonic()
        envs.close()
        assert time.monotonic() - started < 6 and not envs._workers[0].process.is_alive()
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def test_the_worker_timeout_comes_from_the_argument_then_the_environment(monkeypatch):
    monkeypatch.delenv(TIMEOUT_VARIABLE, raising=False)
    assert worker_timeout() == DEFAULT_TIMEOUT >= 60
    assert worker_timeout(5) == 5.0 and worker_timeout(math.inf) == math.inf
    monkeypatch.setenv(TIMEOUT_VARIABLE, "300")
    assert worker_timeout() == 300.0 and worker_timeout(2) == 2.0
    monkeypatch.setenv(TIMEOUT_VARIABLE, "soon")
    with pytest.raises(InvalidArgumentError, match="KPBENCH_WORKER_TIMEOUT 'soon' is not a positive number"):
        worker_timeout()
    for bad in (0, -1, math.nan, True, "5"):
        with pytest.raises(InvalidArgumentError, match=r"timeout .* is not a positive number of seconds"):
            kpbench.make_vec("walker-joints", 2, "sync", timeout=bad)


SCRIPT = """import kpbench
{guard}envs = kpbench.make_vec("walker-joints", 2, vectorization="async")
{indent}envs.reset(seed=0)
{indent}print("stepped", envs.step(envs.action_space.sample())[1].shape)
{indent}envs.close()
"""


@pytest.mark.parametrize("guarded", [False, True])
def test_a_script_without_a_main_guard_is_told_so(guarded, tmp_path):
    """Made at a script's top level, the async env failed with 'worker 1 exited with code 1: close
    it and make a new one', advice that does not name the cause: its workers import the script
    and run it again."""
    import subprocess
    import sys

    script = tmp_path / "train.py"
    guard, indent = ('if __name__ == "__main__":\n    ', "    ") if guarded else ("", "")
    script.write_text(SCRIPT.format(guard=guard, indent=indent))
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    if guarded:
        assert run.returncode == 0 and "stepped (2,)" in run.stdout, run.stderr
    else:
        assert run.returncode == 1
        last = run.stderr.strip().splitlines()[-1]
        assert last.startswith("kpbench.errors.InvalidArgumentError: ") and str(script) in last
        assert 'no `if __name__ == "__main__":` guard' in last and "exited with code" not in run.stderr
