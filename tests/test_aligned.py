"""The aligned env: four observations of one physics state, each equal to its own task's."""

import gymnasium
import numpy as np
import pytest

import kpbench
from kpbench import aligned
from kpbench.errors import InvalidArgumentError, UnknownTaskError
from tests.conftest import random_actions


@pytest.fixture(scope="module")
def walker():
    env = kpbench.make_aligned("walker", "textured")
    yield env
    env.close()


def test_every_key_equals_its_own_task_step_by_step(walker, make_env):
    assert sorted(walker.observation_space) == ["joints", "learned_kp", "pixels", "true_kp"]
    singles = {aligned.observation_key(kpbench.spec(t).observation): make_env(t) for t in walker.task_ids}
    observation, info = walker.reset(seed=11)
    alone = {key: env.reset(seed=11) for key, env in singles.items()}
    for action in random_actions(6, seed=4):
        for key, (value, single_info) in alone.items():
            np.testing.assert_array_equal(observation[key], value, err_msg=key)
            np.testing.assert_array_equal(info["keypoints_2d"], single_info["keypoints_2d"])
            assert walker.observation_space[key].contains(observation[key])
        observation, reward, _, _, info = walker.step(action)
        stepped = {key: env.step(action) for key, env in singles.items()}
        assert {r for _, r, *_ in stepped.values()} == {reward}
        alone = {key: (s[0], s[4]) for key, s in stepped.items()}


def test_the_ids_are_the_newest_versions_and_the_spec_makes_the_same_env():
    ids = aligned.member_ids("cheetah", observations=["joints", "true_kp"])
    assert ids == [kpbench.spec("cheetah-joints").id, kpbench.spec("cheetah-true-kp").id]
    spec = aligned.env_spec(ids)
    remade = gymnasium.make(gymnasium.envs.registration.EnvSpec.from_json(spec.to_json()))
    direct = aligned.AlignedEnv(ids)
    try:
        assert remade.unwrapped.task_ids == ids
        first, _ = remade.reset(seed=2)
        second, _ = direct.reset(seed=2)
        for key in first:
            np.testing.assert_array_equal(first[key], second[key])
    finally:
        remade.close()
        direct.close()


@pytest.mark.parametrize(
    "ids, message",
    [
        (["walker-joints", "cheetah-true-kp"], "differ in domain, background or render"),
        (["walker-joints", "walker-true-kp-textured"], "differ in domain, background or render"),
        (["walker-joints", "walker-joints-v0"], "each observation may appear once"),
        ([], "non-empty list"),
        ("walker-joints", "non-empty list"),
    ],
)
def test_members_must_be_one_scene_of_distinct_observations(ids, message):
    with pytest.raises(InvalidArgumentError, match=message):
        aligned.AlignedEnv(ids)


def test_unknown_observations_and_backgrounds_are_named():
    with pytest.raises(InvalidArgumentError, match="unknown observation"):
        aligned.member_ids("walker", observations=["joints", "depth"])
    with pytest.raises(UnknownTaskError):
        aligned.member_ids("walker", background="purple")


def test_joints_first_still_gives_true_keypoints_to_a_member_that_reads_them():
    """The joints env skips the keypoint projection it never reads; an aligned env whose base is
    joints must still project them for its true-kp member (this once gave None)."""
    env = aligned.AlignedEnv(["walker-joints", "walker-true-kp"], render_mode=None)
    try:
        observation, _ = env.reset(seed=0)
        observation, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        alone = kpbench.make("walker-true-kp", render_mode=None)
        alone.reset(seed=0)
        expected, *_ = alone.step(np.zeros(alone.action_space.shape, dtype=np.float32))
        alone.close()
        np.testing.assert_array_equal(observation["true_kp"], expected)
    finally:
        env.close()
