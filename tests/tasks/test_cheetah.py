from kpbench.tasks import cheetah

from .parity import assert_keypoints_declared, assert_matches_dm_control


def test_dynamics_reward_and_episode_are_dm_control_cheetah_run():
    assert_matches_dm_control("cheetah")


def test_nine_keypoints():
    assert_keypoints_declared("cheetah", 9)


def test_joint_positions_are_qpos_without_rootx():
    # For the cheetah, model order puts rootx first, so this equals dm_control's qpos[1:].
    assert cheetah.JOINT_POSITIONS[:2] == ("rootz", "rooty") and len(cheetah.JOINT_POSITIONS) == 8
