import numpy as np
from dm_control.mujoco import engine

from kpbench import camera
from kpbench.robot import SITE_PREFIX


def test_matrix_and_projection_match_dm_control(make_env):
    env = make_env("walker-true-kp")
    env.reset(seed=3)
    for action in np.random.default_rng(0).uniform(-1, 1, (40, 6)):
        env.step(action)
    physics = env.physics
    camera_id = env.robot.camera_id
    expected = engine.Camera(physics, 128, 128, camera_id).matrix
    np.testing.assert_allclose(env.robot.camera_matrix(), expected, rtol=1e-9, atol=1e-9)

    world = physics.named.data.site_xpos[[SITE_PREFIX + name for name in env.robot.keypoint_names]]
    homogeneous = np.c_[world, np.ones(len(world))] @ expected.T
    pixels = homogeneous[:, :2] / homogeneous[:, 2:]
    np.testing.assert_allclose(env.robot.project(env.robot.keypoints_camera()), pixels, atol=1e-3)


def test_camera_frame_looks_down_negative_z():
    points = np.array([[0.0, 0.0, -2.0], [1.0, 0.0, -2.0], [0.0, 1.0, -2.0]])
    pixels = camera.project(points, camera.intrinsic(45.0, 128, 128).T)
    np.testing.assert_allclose(pixels[0], [63.5, 63.5])
    assert pixels[1, 0] > 63.5  # right in the camera frame is right in the image
    assert pixels[2, 1] < 63.5  # up in the camera frame is up in the image (smaller row)


def test_normalized_points_map_to_pixel_centres_in_their_own_dtype():
    points = np.array([[-1.0, 1.0], [0.0, 0.5]], dtype=np.float32)
    pixels = camera.normalized_to_pixels(points, 128)
    assert pixels.dtype == np.float32
    np.testing.assert_array_equal(pixels, np.array([[0.0, 127.0], [63.5, 95.25]], dtype=np.float32))
    many = np.random.default_rng(0).uniform(-1, 1, (50, 8, 2)).astype(np.float32)
    assert camera.normalized_to_pixels(many, 64).tobytes() == ((many + 1) / 2 * 63).tobytes()  # the same operations
