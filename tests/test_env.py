import copy
import pickle
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import kpbench
from kpbench.errors import InvalidActionError, InvalidArgumentError, UnknownTaskError

from conftest import ALL_IDS, random_actions, thinned

DIMS = {
    ("cheetah", "joints"): (17,),
    ("walker", "joints"): (17,),
    ("cheetah", "true-kp"): (36,),
    ("walker", "true-kp"): (33,),
    ("cheetah", "pixels"): (128, 128, 3),
    ("walker", "pixels"): (128, 128, 3),
    ("cheetah", "learned-kp"): (29,),
    ("walker", "learned-kp"): (29,),
}


@pytest.fixture(scope="module")
def built_env(task_id):
    """One env per id, shared by the tests that only build, reset and step it (pytest runs them
    id by id, so one is alive at a time)."""
    env = kpbench.make(task_id)
    yield env
    env.close()


@pytest.mark.parametrize("task_id", ALL_IDS, scope="module")
def test_gymnasium_check_env(task_id, built_env):
    env = built_env
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Unbounded Box observations are what MuJoCo envs have; Gymnasium warns about them.
        warnings.filterwarnings("ignore", message=".*Box observation space (maximum|minimum) value is")
        warnings.filterwarnings("ignore", message=".*Not able to test alternative render modes")
        check_env(env, skip_render_check=False)


@pytest.mark.parametrize("task_id", ALL_IDS, scope="module")
def test_spaces_and_dimensions(task_id, built_env):
    env = built_env
    task = kpbench.spec(task_id)
    assert env.observation_space.shape == DIMS[(task.domain, task.observation)]
    assert env.action_space.shape == (6,) and env.action_space.dtype == np.float32
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
    observation, info = env.reset(seed=0)
    assert env.observation_space.contains(observation)
    k = {"cheetah": 9, "walker": 8}[task.domain]
    assert info["keypoints_2d"].shape == (k, 2) and info["keypoints_3d"].shape == (k, 3)


@pytest.mark.parametrize("task_id", thinned(ALL_IDS))
def test_full_episode_is_deterministic(task_id, make_env):
    """Two instances, one seed, one action sequence: identical observations, rewards and frames
    over a whole 1000-step episode, which ends truncated, never terminated."""
    first, second = make_env(task_id), make_env(task_id)
    pixels = kpbench.spec(task_id).observation == "pixels"
    obs_a, info_a = first.reset(seed=11)
    obs_b, info_b = second.reset(seed=11)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert info_a["texture"] == info_b["texture"]
    total = 0.0
    for step, action in enumerate(random_actions(1000, seed=1)):
        obs_a, reward_a, terminated_a, truncated_a, info_a = first.step(action)
        obs_b, reward_b, terminated_b, truncated_b, info_b = second.step(action)
        np.testing.assert_array_equal(obs_a, obs_b)
        assert reward_a == reward_b and 0.0 <= reward_a <= 1.0
        assert not terminated_a and not terminated_b
        assert truncated_a == truncated_b == (step == 999)
        np.testing.assert_array_equal(info_a["state"], info_b["state"])
        if not pixels and step % 50 == 0:
            np.testing.assert_array_equal(first.render(), second.render())
        total += reward_a
    assert 0.0 <= total <= 1000.0
    with pytest.raises(RuntimeError, match="reset"):
        first.step(np.zeros(6))


@pytest.mark.parametrize(
    "action, message",
    [
        (np.zeros(5), r"shape \(5,\), expected \(6,\)"),
        (np.full(6, np.nan), "NaN"),
        (np.array([0, 0, np.inf, 0, 0, 0]), "NaN or infinite"),
        ("forward", "not an array of numbers"),
        (np.zeros((2, 6)), "shape"),
        (None, "not an array of numbers"),
    ],
)
def test_bad_actions_get_a_clear_error(action, message, make_env):
    env = make_env("cheetah-joints")
    env.reset(seed=0)
    before = env.physics.get_state()
    with pytest.raises(InvalidActionError, match=message):
        env.step(action)
    np.testing.assert_array_equal(env.physics.get_state(), before)  # nothing was stepped


def test_step_before_reset_and_bad_options(make_env):
    env = make_env("walker-joints")
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"difficulty": 3})
    with pytest.raises(ValueError, match="render_mode"):
        kpbench.make("walker-joints", render_mode="human")


def test_restore_reproduces_the_frame(make_env):
    env = make_env("cheetah-pixels-textured")
    env.reset(seed=2)
    for action in random_actions(30):
        frame, _, _, _, info = env.step(action)
    state, texture = info["state"], info["texture"]
    env.reset(seed=99)  # another pose and, almost surely, another texture
    np.testing.assert_array_equal(env.restore(state, texture), frame)


def test_render_returns_the_current_frame(make_env):
    env = make_env("walker-pixels")
    observation, _ = env.reset(seed=0)
    np.testing.assert_array_equal(env.render(), observation)
    assert kpbench.make("walker-joints", render_mode=None).render() is None


@pytest.mark.parametrize("task_id", ["", None, "kpbench/", 3])
def test_a_task_id_must_be_a_non_empty_string(task_id):
    with pytest.raises(UnknownTaskError, match="a kpbench task id is a non-empty string such as 'walker-joints'"):
        kpbench.make(task_id)


@pytest.mark.parametrize("value", ["no", "yes", 1, None])
def test_include_confidence_must_be_true_or_false(value):
    with pytest.raises(InvalidArgumentError, match=f"include_confidence must be True or False, got {value!r}"):
        kpbench.make("cheetah-learned-kp", include_confidence=value)


@pytest.mark.parametrize("texture", [2.5, "3", True])
def test_the_texture_option_must_be_an_integer(texture, make_env):
    env = make_env("cheetah-pixels-textured")
    with pytest.raises(InvalidArgumentError, match="reset option texture must be an integer index into the pool"):
        env.reset(options={"texture": texture})
    assert env.reset(seed=0, options={"texture": np.int64(7)})[1]["texture"] == "train-007"
    with pytest.raises(InvalidArgumentError, match="reset options must be a dict"):
        env.reset(options="texture")


def _eager_info(env) -> dict:
    """The info the env had before it was computed on demand: every value made at once."""
    keypoints_camera = env.robot.keypoints_camera()
    return {
        "keypoints_2d": env.robot.project(keypoints_camera),
        "keypoints_3d": keypoints_camera.astype(np.float32),
        "state": env.robot.state(),
        "texture": env.texture,
    }


def _assert_same_info(info, expected) -> None:
    assert list(info) == list(expected) and len(info) == len(expected)
    for key, value in expected.items():
        np.testing.assert_array_equal(info[key], value)
        assert np.asarray(info[key]).dtype == np.asarray(value).dtype


@pytest.mark.parametrize("task_id", ["cheetah-true-kp", "walker-joints"])  # joints: from a keypoints snapshot
def test_info_computed_on_demand_holds_the_step_values_however_read(task_id, make_env):
    env = make_env(task_id)
    env.reset(seed=3)
    reads = {
        "getitem": lambda info: {key: info[key] for key in info},
        "dict": dict,
        "unpacking": lambda info: {**info},
        "copy": copy.copy,
        "deepcopy": copy.deepcopy,
        "pickle": lambda info: pickle.loads(pickle.dumps(info)),
        "items": lambda info: dict(info.items()),
        "values": lambda info: dict(zip(info.keys(), info.values())),
        "get": lambda info: {key: info.get(key) for key in info},
        "method copy": lambda info: info.copy(),
        "union": lambda info: info | {},
    }
    for name, read in reads.items():
        *_, info = env.step(np.full(env.action_space.shape, 0.3))
        expected = _eager_info(env)
        env.step(np.zeros(env.action_space.shape))  # the physics moves on before the info is read
        assert isinstance(info, dict), name
        _assert_same_info(read(info), expected)
        _assert_same_info(info, expected)
    assert type(pickle.loads(pickle.dumps(info))) is dict
    del info["keypoints_3d"]
    info["state"] = "replaced"
    assert sorted(info.items())[0][0] == "keypoints_2d" and info["state"] == "replaced"
    assert "keypoints_2d" in repr(info) and "object at" not in repr(info)


def test_the_physics_step_matches_dm_control_and_raises_its_error(make_env):
    from dm_control.rl.control import PhysicsError

    env, twin = make_env("walker-joints"), make_env("walker-joints")
    assert env._stepper.direct
    env.reset(seed=5), twin.reset(seed=5)
    for _ in range(5):
        action = np.full(env.action_space.shape, 0.7)
        env.step(action)
        twin._task.before_step(action, twin.physics)
        twin.physics.step(twin._substeps)  # dm_control's own Physics.step
        np.testing.assert_array_equal(env.robot.state(), twin.robot.state())
    env.physics.data.qvel[:] = np.inf  # diverged: MuJoCo warns, and dm_control raises
    with pytest.raises(PhysicsError, match="Physics state is invalid"):
        env.step(np.zeros(env.action_space.shape))


def test_a_loop_that_never_reads_info_never_projects(make_env, monkeypatch):
    env = make_env("cheetah-joints")
    calls = []
    project = env.robot.project
    monkeypatch.setattr(env.robot, "project", lambda points: calls.append(1) or project(points))
    env.reset(seed=0)
    infos = [env.step(np.zeros(env.action_space.shape))[-1] for _ in range(3)]
    assert calls == []
    infos[0]["keypoints_2d"]
    assert calls == [1]
