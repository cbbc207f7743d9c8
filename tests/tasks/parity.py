"""Checks that a kpbench domain is dm_control's task: same dynamics, reward and episode length."""

from __future__ import annotations

import numpy as np
from dm_control import suite
from gymnasium.utils import seeding

import kpbench
from kpbench.tasks import DOMAINS


def assert_matches_dm_control(domain: str, seed: int = 5) -> None:
    module = DOMAINS[domain]
    ours = kpbench.make(f"{domain}-joints")
    ours.reset(seed=seed)
    # kpbench seeds dm_control's RandomState from the Gymnasium seed; do the same for the suite env.
    dm_seed = int(seeding.np_random(seed)[0].integers(2**31))
    theirs = suite.load(domain, module.suite_task, task_kwargs={"random": dm_seed})
    timestep = theirs.reset()
    assert theirs.control_timestep() == module.control_timestep
    np.testing.assert_array_equal(ours.physics.get_state(), theirs.physics.get_state())
    actions = np.random.default_rng(0).uniform(-1, 1, (module.episode_steps, ours.action_space.shape[0]))
    for step, action in enumerate(actions):
        _, reward, terminated, truncated, _ = ours.step(action)
        timestep = theirs.step(action)
        assert reward == timestep.reward, f"step {step}"
        np.testing.assert_array_equal(ours.physics.get_state(), theirs.physics.get_state())
        assert truncated == timestep.last() and not terminated
    assert timestep.last()  # dm_control's episode is EPISODE_STEPS long too
    ours.close()


def assert_keypoints_declared(domain: str, count: int) -> None:
    module = DOMAINS[domain]
    names = list(module.keypoint_names)
    assert len(names) == len(set(names)) == count
    env = kpbench.make(f"{domain}-true-kp")
    bodies = {env.physics.model.id2name(i, "body") for i in range(env.physics.model.nbody)}
    assert {keypoint.body for keypoint in module.keypoints} <= bodies
    assert env.observation_space.shape == (3 * count + 9,)
    env.close()
