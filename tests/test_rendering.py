import ctypes.util
import os
import subprocess
import sys

import numpy as np

import kpbench

from conftest import random_actions

EXIT_SCRIPT = """
import numpy as np, kpbench
for task_id in ["walker-pixels", "cheetah-true-kp-textured"]:
    env = kpbench.make(task_id)
    env.reset(seed=0)
    env.step(np.zeros(6))
    env.render()
{close}
print("done")
"""


def _run(script: str, **environment: str) -> subprocess.CompletedProcess:
    env = {**os.environ, **environment}
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)


def test_frames_are_fresh_rgb_arrays(make_env):
    env = make_env("cheetah-pixels-default")
    first, _ = env.reset(seed=0)
    assert first.shape == (128, 128, 3) and first.dtype == np.uint8
    second, *_ = env.step(random_actions(1)[0])
    assert first is not second and first.base is None
    assert first.max(axis=2).mean() > 10  # the stock look has a skybox and a floor


def test_the_bare_render_floor_draws_the_frame_render_returns(make_env):
    env = make_env("walker-pixels")
    frame, _ = env.reset(seed=0)
    env._renderer.render_bare(env._data)  # the floor of kpbench bench env --targets
    np.testing.assert_array_equal(env._renderer._pixels[::-1], frame)
    env.close()  # from the state render_bare leaves: the context still current


def test_close_releases_the_context_and_rendering_reopens_it():
    env = kpbench.make("walker-pixels")
    frame, _ = env.reset(seed=0)
    assert env._renderer._context is not None
    env.close()
    assert env._renderer._context is None
    np.testing.assert_array_equal(env.render(), frame)
    env.close()
    env.close()  # closing twice is harmless


def test_process_exit_prints_no_gl_traceback():
    for close in ("", "    env.close()"):
        result = _run(EXIT_SCRIPT.format(close=close))
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip() == "done"
        assert "Traceback" not in result.stderr and "Error" not in result.stderr, result.stderr


THREADS_SCRIPT = """
import threading, numpy as np, kpbench
env, frames = kpbench.make("walker-pixels"), {}
def in_a_thread(work):
    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
in_a_thread(lambda: frames.setdefault("thread", env.reset(seed=0)[0]))
env.close()  # from another thread than the one that rendered (it has ended)
frames["main"] = env.reset(seed=0)[0]  # reopened here
in_a_thread(lambda: frames.setdefault("again", env.reset(seed=0)[0]))  # rendered here, then there
env.reset(seed=0)
in_a_thread(env.close)  # rendered in the main thread, closed in another
assert np.array_equal(frames["thread"], frames["main"]) and np.array_equal(frames["main"], frames["again"])
left_open = kpbench.make("cheetah-pixels")
in_a_thread(lambda: left_open.reset(seed=0))  # rendered in a thread that has ended, closed at exit
print("done")
"""


def test_an_env_rendered_in_one_thread_closes_from_another_and_exit_is_quiet():
    """EGL binds a context to the thread that made it current, even once that thread has ended:
    closing from another thread raised EGLError (EGL_BAD_ACCESS), and again at exit."""
    result = _run(THREADS_SCRIPT)
    assert result.returncode == 0 and result.stdout.strip() == "done", result.stderr[-3000:]
    assert "Traceback" not in result.stderr and "Error" not in result.stderr, result.stderr[-3000:]


def test_backend_is_egl_unless_the_user_chose():
    result = _run(
        "import kpbench, os; print(os.environ['MUJOCO_GL'], os.environ['LP_NUM_THREADS'])",
        MUJOCO_GL="",
        LP_NUM_THREADS="",
    )
    assert result.stdout.split() in (["egl", "0"], ["osmesa", "0"])
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "LP_NUM_THREADS")}
    unset = subprocess.run(
        [sys.executable, "-c", "import kpbench, os; print(os.environ['MUJOCO_GL'])"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert unset.stdout.strip() == "egl"


def test_a_missing_backend_gets_one_clear_line():
    script = "import kpbench\nenv = kpbench.make('walker-pixels')\nenv.reset()\nprint('rendered')"
    result = _run(script, MUJOCO_GL="osmesa")
    if ctypes.util.find_library("OSMesa"):
        assert result.returncode == 0 and "rendered" in result.stdout
    else:
        assert result.returncode != 0
        last = result.stderr.strip().splitlines()[-1]
        assert "RenderBackendError" in last and "libosmesa6" in last and "libegl1" in last


def test_without_any_gl_library_state_tasks_run_and_frames_explain():
    script = """
import ctypes.util
ctypes.util.find_library = lambda name: None  # a machine with neither libEGL nor libOSMesa
import numpy as np, kpbench
env = kpbench.make("walker-joints")
env.reset(seed=0)
env.step(np.zeros(6))
print("stepped")
try:
    kpbench.make("walker-pixels").reset()
except kpbench.errors.RenderBackendError as error:
    print(error)
"""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=60)
    lines = result.stdout.strip().splitlines()
    assert result.returncode == 0 and lines[0] == "stepped", result.stderr
    assert "MUJOCO_GL=disable" in lines[1] and "libegl1" in lines[1] and len(lines) == 2
