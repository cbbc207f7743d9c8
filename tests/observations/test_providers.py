import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import kpbench
from kpbench import observations

from .plugins import install_plugin
from conftest import random_actions


@pytest.mark.parametrize("domain", ["cheetah", "walker"])
def test_joints_are_selected_by_name(domain, make_env):
    env = make_env(f"{domain}-joints")
    observation, _ = env.reset(seed=4)
    for action in random_actions(20):
        observation, *_ = env.step(action)
    named = env.physics.named.data.qpos
    expected = [float(named[name][0]) for name in env.robot.joint_names] + list(env.physics.data.qvel)
    np.testing.assert_allclose(observation, np.array(expected, dtype=np.float32))
    assert "rootx" not in env.robot.joint_names and len(env.robot.joint_names) == 8


def test_walker_joints_skip_rootx_though_it_is_second():
    # dm_control's walker orders rootz, rootx, rooty: qpos[1:] would keep rootx and drop rootz.
    env = kpbench.make("walker-joints")
    env.reset(seed=0)
    for action in random_actions(100):
        observation, *_ = env.step(action)
    qpos = env.physics.data.qpos
    assert observation[0] == np.float32(qpos[0])  # rootz
    assert observation[1] == np.float32(qpos[2])  # rooty
    assert not np.isclose(observation[:8], np.float32(qpos[1])).any()  # rootx, which has moved


@pytest.mark.parametrize("domain", ["cheetah", "walker"])
def test_true_keypoints_are_camera_frame_points_and_velocities(domain, make_env):
    env = make_env(f"{domain}-true-kp")
    env.reset(seed=1)
    for action in random_actions(300):
        observation, _, _, _, info = env.step(action)
    k = env.robot.num_keypoints
    np.testing.assert_allclose(observation[: 3 * k], info["keypoints_3d"].ravel())
    np.testing.assert_allclose(observation[3 * k :], env.physics.data.qvel.astype(np.float32))
    # Camera frame: in front of the camera and bounded however far the robot has run.
    assert (info["keypoints_3d"][:, 2] < 0).all() and np.abs(observation[: 3 * k]).max() < 5


def _poses(env, count: int, rng: np.random.Generator):
    """States from random-action rollouts and from random joint configurations within limits."""
    states = []
    env.reset(seed=int(rng.integers(1000)))
    for step, action in enumerate(random_actions(count * 5 // 2, seed=int(rng.integers(1000)))):
        *_, info = env.step(action)
        if step % 5 == 0:
            states.append(info["state"])
    model = env.physics.model
    limited = np.flatnonzero(model.jnt_limited == 1)
    pitch = model.jnt_qposadr[model.name2id("rooty", "joint")]
    for _ in range(count - len(states)):
        state = states[int(rng.integers(len(states)))].copy()
        low, high = model.jnt_range[limited].T
        state[model.jnt_qposadr[limited]] = rng.uniform(low, high)
        state[pitch] = rng.uniform(-0.6, 0.6)
        states.append(state)
    return states


@pytest.mark.parametrize("domain", ["cheetah", "walker"])
def test_true_2d_keypoints_land_on_the_robot(domain, make_env):
    env = make_env(f"{domain}-true-kp")
    rng = np.random.default_rng(0)
    on_robot = []
    for state in _poses(env, 200, rng):
        frame = env.restore(state)
        pixels = env.robot.project(env.robot.keypoints_camera())
        for x, y in np.rint(pixels).astype(int):
            inside = 0 <= x < 128 and 0 <= y < 128
            on_robot.append(inside and frame[y, x].max() > 0)
    assert np.mean(on_robot) >= 0.9, f"only {np.mean(on_robot):.1%} of keypoints fall on the robot"


PLUGIN = """
import numpy as np
from gymnasium import spaces

from kpbench.observations import ObservationProvider


class Heights(ObservationProvider):
    name = "test-heights"

    @classmethod
    def space_for(cls, task, sizes):
        return spaces.Box(-np.inf, np.inf, (sizes.keypoints,), np.float32)

    def observe(self, view):
        return view.keypoints_camera[:, 1].astype(np.float32)
"""

USE_PLUGIN = """
import numpy as np
import kpbench

env = kpbench.make("walker-test-heights-textured")
observation, info = env.reset(seed=0)
np.testing.assert_allclose(observation, info["keypoints_3d"][:, 1])
assert kpbench.observation_shape("cheetah-test-heights") == (9,)
assert "walker-test-heights-v0" in kpbench.list_tasks()
print("plug-in ok")
"""


def _install_plugin(folder: Path, entry: str) -> dict:
    """A distribution on sys.path whose metadata declares one kpbench.observations entry point."""
    return install_plugin(folder, PLUGIN, [entry])


def test_a_plugin_provider_is_one_entry_point(tmp_path):
    environment = _install_plugin(tmp_path, "heights = kpbench_test_plugin:Heights")
    run = subprocess.run([sys.executable, "-c", USE_PLUGIN], env=environment, capture_output=True, text=True)
    assert run.returncode == 0 and "plug-in ok" in run.stdout, run.stderr[-2000:]
    assert not any("test-heights" in task_id for task_id in kpbench.list_tasks())


def test_a_broken_plugin_is_skipped_with_a_warning(tmp_path):
    environment = _install_plugin(tmp_path, "broken = kpbench_test_plugin:NoSuchClass")
    code = "import kpbench; print(len(kpbench.list_tasks()))"
    run = subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.split()[-1] == str(len(kpbench.list_tasks())), run.stderr[-2000:]
    assert "failed to load" in run.stderr


def test_the_built_in_providers_are_one_static_tuple():
    assert tuple(observations.PROVIDERS)[:4] == ("joints", "true-kp", "pixels", "learned-kp")
    assert tuple(observations.PROVIDERS.values())[:4] == observations.BUILT_IN
    with pytest.raises(TypeError):
        observations.PROVIDERS["other"] = observations.Joints  # read-only: no registration at run time
