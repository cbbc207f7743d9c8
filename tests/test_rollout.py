import numpy as np

import kpbench
from kpbench import media, rollout


def _by_hand(task_id: str, steps: int, seed: int) -> list[np.ndarray]:
    """The frames of the same episode, stepped here."""
    env = kpbench.make(task_id)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    frames = [env.render()]
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        frames.append(env.render())
        if terminated or truncated:
            env.reset()
    env.close()
    return frames


def test_a_rollout_renders_the_first_and_every_stepped_state():
    episode = rollout.random_rollout("cheetah-pixels", 4, seed=3)
    assert episode.task_id == "cheetah-pixels-v0" and episode.fps > 0 and len(episode.frames) == 5
    for frame, expected in zip(episode.frames, _by_hand("cheetah-pixels", 4, 3)):
        np.testing.assert_array_equal(frame, expected)
    assert not np.array_equal(episode.frames[0], episode.frames[-1])


def test_the_last_state_only_and_the_keypoint_picture():
    picture = rollout.with_keypoints(2)
    (last,) = rollout.random_rollout("walker-true-kp", 3, seed=1, picture=picture, every_step=False).frames
    everything = rollout.random_rollout("walker-true-kp", 3, seed=1, picture=picture).frames
    np.testing.assert_array_equal(last, everything[-1])
    plain = rollout.random_rollout("walker-true-kp", 3, seed=1, picture=rollout.with_keypoints(2, overlay=False))
    np.testing.assert_array_equal(plain.frames[-1], media.upscale(_by_hand("walker-true-kp", 3, 1)[-1], 2))
    assert last.shape == (256, 256, 3) and not np.array_equal(last, plain.frames[-1])


def test_a_rollout_resets_when_an_episode_ends(monkeypatch):
    resets = []
    original = kpbench.env.KeypointEnv.reset

    def counted(self, *args, **kwargs):
        resets.append(kwargs.get("seed"))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(kpbench.env.KeypointEnv, "reset", counted)
    step = kpbench.env.KeypointEnv.step

    def truncates_the_first_step(self, action):
        observation, reward, terminated, _, info = step(self, action)
        return observation, reward, terminated, len(resets) == 1, info

    monkeypatch.setattr(kpbench.env.KeypointEnv, "step", truncates_the_first_step)
    assert len(rollout.random_rollout("cheetah-joints", 3, seed=5).frames) == 4
    assert resets == [5, None]
