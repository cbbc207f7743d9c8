import numpy as np

import kpbench
from kpbench.tasks import walker

from .parity import assert_keypoints_declared, assert_matches_dm_control


def test_dynamics_reward_and_episode_are_dm_control_walker_walk():
    assert_matches_dm_control("walker")


def test_eight_keypoints():
    assert_keypoints_declared("walker", 8)


def test_joint_positions_skip_rootx_which_comes_second():
    env = kpbench.make("walker-joints")
    model = env.physics.model
    assert [model.id2name(j, "joint") for j in range(3)] == ["rootz", "rootx", "rooty"]
    assert "rootx" not in walker.JOINT_POSITIONS and len(walker.JOINT_POSITIONS) == 8
    env.close()


def test_left_leg_is_drawn_in_its_own_colour_and_nothing_else_changes():
    env = kpbench.make("walker-pixels")
    model = env.physics.model
    left = [model.name2id(name, "geom") for name in walker.LEFT_LEG_GEOMS]
    right = [model.name2id(name.replace("left", "right"), "geom") for name in walker.LEFT_LEG_GEOMS]
    assert np.allclose(model.geom_rgba[left], walker.LEFT_LEG_RGBA)
    assert not np.isclose(model.geom_rgba[right], walker.LEFT_LEG_RGBA).all(axis=1).any()
    frame, _ = env.reset(seed=0)
    pink = (frame[..., 0] > 120) & (frame[..., 1] < 100) & (frame[..., 2] > 100)
    assert pink.sum() > 50  # the left leg is visible in the side view
    env.close()
