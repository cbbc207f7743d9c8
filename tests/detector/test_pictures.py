import numpy as np

from kpbench import media, rollout
from kpbench.camera import normalized_to_pixels
from kpbench.detector import evaluate, pictures
from kpbench.observations.network import DetectorConfig, KeypointDetector


def test_episode_frames_draw_the_detector_s_keypoints_on_each_frame_of_the_rollout():
    detector = KeypointDetector(DetectorConfig(keypoints=3))
    episode = pictures.episode_frames(detector, "cheetah-pixels", steps=9, seed=2, scale=2)
    plain = rollout.random_rollout("cheetah-pixels", 9, seed=2)
    assert len(episode.frames) == 10 and episode.fps == plain.fps and episode.task_id == plain.task_id
    keypoints, confidence = evaluate.detect(detector, np.stack(plain.frames[-1:]))
    expected = media.overlay_keypoints(plain.frames[-1], normalized_to_pixels(keypoints[0], 128), 2, confidence[0])
    np.testing.assert_array_equal(episode.frames[-1], expected)
