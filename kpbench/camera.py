"""Camera geometry: the one place that turns world points into camera-frame and pixel coordinates.

Conventions follow ``dm_control.mujoco.engine.Camera.matrix``: pixel x grows to the right, pixel y
grows downwards, both measured in the (width, height) frame that the renderer produces. Camera
frame: x right, y up, and the camera looks along -z. Detectors give points in [-1, 1] across the
frame instead (``normalized_to_pixels``).
"""

from __future__ import annotations

import numpy as np


def focal_length(fovy_degrees: float, height: int) -> float:
    """Focal length in pixels of a camera with vertical field of view ``fovy_degrees``."""
    return 0.5 * height / np.tan(np.deg2rad(fovy_degrees) / 2)


def to_camera_frame(points: np.ndarray, cam_pos: np.ndarray, cam_xmat: np.ndarray) -> np.ndarray:
    """(K, 3) world points -> (K, 3) points in the camera's frame; ``cam_xmat`` as MuJoCo's
    ``data.cam_xmat`` row (9,) or (3, 3)."""
    return (points - cam_pos) @ cam_xmat.reshape(3, 3)


def intrinsic(fovy_degrees: float, width: int, height: int) -> np.ndarray:
    """The 3x3 matrix taking camera-frame points to homogeneous pixel coordinates."""
    f = focal_length(fovy_degrees, height)
    return np.array([[-f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])


def project(points_camera: np.ndarray, intrinsic_transposed: np.ndarray) -> np.ndarray:
    """(K, 3) camera-frame points -> (K, 2) float32 pixel coordinates (x, y); the second argument
    is ``intrinsic(...).T``, transposed once by the caller."""
    homogeneous = points_camera @ intrinsic_transposed
    return (homogeneous[:, :2] / homogeneous[:, 2:]).astype(np.float32)


def matrix(cam_pos: np.ndarray, cam_xmat: np.ndarray, fovy_degrees: float, width: int, height: int) -> np.ndarray:
    """The 3x4 projection matrix: pixel = (u / s, v / s) of ``matrix @ [x, y, z, 1]``."""
    rotation = cam_xmat.reshape(3, 3).T
    extrinsic = np.concatenate([rotation, (-rotation @ cam_pos)[:, None]], axis=1)
    return intrinsic(fovy_degrees, width, height) @ extrinsic


def normalized_to_pixels(points: np.ndarray, width: int) -> np.ndarray:
    """Points in [-1, 1] (-1 and 1 the centres of the first and last pixel) -> pixel coordinates
    of a ``width``-wide square frame, in the points' own dtype."""
    return (points + 1) / 2 * (width - 1)
