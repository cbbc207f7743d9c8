"""Whole episodes from a dataset file: every array agrees with replaying the file's actions in
the env, the observations with what each task returns, and files without episodes are refused."""

import numpy as np
import pytest

import kpbench
from kpbench import datasets
from kpbench.datasets import episodes as episodes_module
from kpbench.errors import InvalidArgumentError
from tests.datasets.conftest import POLICY


@pytest.fixture(scope="module")
def env():
    aligned = kpbench.make_aligned("walker")
    yield aligned
    aligned.close()


def test_every_observation_is_what_the_tasks_return_in_that_state(episodes, env):
    assert env.task_ids == episodes.task_ids
    for episode in (episodes[0], episodes[-1]):
        states = np.concatenate((episodes._columns["qpos"], episodes._columns["qvel"]), axis=1)[
            episodes._columns["episode"] == episode.id
        ]
        for t, state in enumerate(states):
            env.base.restore(state)
            for key, value in env.observe(env.base._view()[0]).items():
                np.testing.assert_array_equal(episode.observations[key][t], value, err_msg=f"{key} at {t}")


def test_replaying_the_actions_gives_the_rewards_and_the_next_states(episodes, env):
    # Restoring a state does not restore the solver's warm start: the replay agrees to rounding.
    for episode in (episodes[1], episodes[2]):
        env.reset(seed=0)
        first = episodes._columns["episode"] == episode.id
        env.base.restore(np.concatenate((episodes._columns["qpos"][first][0], episodes._columns["qvel"][first][0])))
        for t, action in enumerate(episode.actions):
            observation, reward, _, _, info = env.step(action)
            assert episode.rewards[t] == pytest.approx(reward, abs=1e-4)
            np.testing.assert_allclose(episode.observations["joints"][t + 1], observation["joints"], atol=1e-4)
            np.testing.assert_allclose(episode.infos["keypoints_2d"][t + 1], info["keypoints_2d"], atol=1e-2)


def test_an_episode_has_minari_s_lengths_and_ends_truncated(episodes):
    assert len(episodes) == 4 and sorted(episodes.observation_keys) == ["joints", "learned_kp", "pixels", "true_kp"]
    for episode in episodes:
        steps = 20
        assert episode.actions.shape == (steps, 6) and episode.rewards.shape == (steps,)
        assert all(len(v) == steps + 1 for v in episode.observations.values())
        assert len(episode.infos["keypoints_2d"]) == steps + 1
        assert not episode.terminations.any() and episode.truncations.tolist() == [False] * (steps - 1) + [True]
        assert episode.episode_return == pytest.approx(float(episode.rewards.sum()))
    assert sorted(e.source for e in episodes) == [POLICY, POLICY, "random", "random"]


def test_returns_come_from_the_rewards_alone(episodes, action_dataset):
    by_source = episodes_module.returns_by_source(action_dataset)
    expected = {source: [e.episode_return for e in episodes if e.source == source] for source in ("random", POLICY)}
    assert by_source.keys() == expected.keys()
    for source, returns in expected.items():
        assert by_source[source] == pytest.approx(returns)
    assert episodes_module.returns_summary(action_dataset)["episodes"] == 4


def test_the_splits_partition_the_episodes(action_dataset):
    train = datasets.load(action_dataset, split="train", kind="episodes", observations=["joints"])
    test = datasets.load(action_dataset, split="test", kind="episodes", observations=["joints"])
    assert sorted(e.id for e in [*train, *test]) == [0, 1, 2, 3] and len(test) >= 1
    assert list(train[0].observations) == ["joints"]


def test_random_poses_are_not_episodes(small_dataset):
    with pytest.raises(datasets.DatasetError, match="random poses, not episodes"):
        datasets.load(small_dataset, kind="episodes")


def test_bad_arguments_are_named(action_dataset):
    with pytest.raises(InvalidArgumentError, match="split 'val'"):
        datasets.load(action_dataset, split="val", kind="episodes")
    with pytest.raises(InvalidArgumentError, match="unknown observation"):
        datasets.load(action_dataset, kind="episodes", observations=["depth"])
    with pytest.raises(InvalidArgumentError, match="'numpy' or 'episodes'"):
        datasets.load(action_dataset, kind="minari")


def test_a_whole_episode_is_one_time_limit_and_no_more(tmp_path):
    plan = datasets.Plan("cheetah-joints", 1001, ("random",), seed=1, episode_steps=1001, shards=1)
    (episode,) = datasets.load(
        datasets.collect(plan, tmp_path / "whole.h5", progress=False),
        kind="episodes",
        split="all",
        observations=["joints"],
    )
    assert episode.total_steps == 1000 and episode.truncations[-1]
    with pytest.raises(InvalidArgumentError, match="at most 1001 frames"):
        datasets.Plan("cheetah-joints", 1002, ("random",), seed=1, episode_steps=1002)
