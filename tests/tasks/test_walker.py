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
