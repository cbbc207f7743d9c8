import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv

import kpbench
from kpbench.rl import RslRlVecEnv


@pytest.mark.parametrize("vectorization", ["sync", "async"])
def test_adapter_clips_resets_within_the_step_and_logs_episodes(vectorization):
    env = RslRlVecEnv("cheetah-joints", 2, seed=3, vectorization=vectorization)
    try:
        assert isinstance(env, VecEnv) and env.num_actions == 6 and env.max_episode_length == 1000
        observations = env.get_observations()
        assert observations["policy"].shape == (2, 17) and observations["policy"].dtype == torch.float32
        actions = torch.from_numpy(np.random.default_rng(0).uniform(-3, 3, (1000, 2, 6)).astype(np.float32))
        total = torch.zeros(2)
        for step, action in enumerate(actions):
            observations, rewards, dones, extras = env.step(action)
            total += rewards
            assert bool(dones.any()) == (step == 999) and ("log" in extras) == (step == 999)
        assert dones.dtype == torch.long and extras["time_outs"].all()
        assert extras["log"]["/episode/length"] == 1000 and (env.episode_length_buf == 0).all()
        np.testing.assert_allclose(extras["log"]["/episode/return"], float(total.mean()), rtol=1e-5)
    finally:
        env.close()
    single = kpbench.make("cheetah-joints")
    single.reset(seed=3)
    single_total = sum(single.step(np.clip(a[0].numpy(), -1, 1))[1] for a in actions)
    np.testing.assert_allclose(float(total[0]), single_total, rtol=1e-6)  # actions were clipped, as here
    np.testing.assert_allclose(observations["policy"][0].numpy(), single.reset()[0])  # the next episode's start
    single.close()
