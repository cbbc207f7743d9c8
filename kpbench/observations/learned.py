"""The ``learned-kp`` observation: the K keypoints a detector finds in the frame, (x, y) in
[-1, 1], then the joint velocities (10 x 2 + 9 = 29 dims with the shipped detectors), then, with
``include_confidence=True``, the K confidences (39 dims).

Each task version pins the sha256 of its weights (``TaskSpec.weights_sha256``); the shipped file
with that sha256 is found through ``weights.manifest``, so retrained weights are a new task
version and old results stay comparable. The network runs in onnxruntime, from the ONNX graph
exported once from the pinned safetensors (``graphs``: shipped beside the shipped weights, cached
for others). Torch is imported only to export a graph that is neither shipped nor cached.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from gymnasium import spaces

from kpbench import camera
from kpbench.observations import graphs, weights
from kpbench.observations.base import ObservationProvider, StepView

if TYPE_CHECKING:
    from kpbench.observations.onnx_detector import OnnxDetector
    from kpbench.robot import Robot, Sizes
    from kpbench.spec import TaskSpec


def _space(task: TaskSpec, sizes: Sizes, keypoints: int) -> spaces.Box:
    confidences = keypoints if task.include_confidence else 0
    low = np.r_[np.full(2 * keypoints, -1.0), np.full(sizes.nv, -np.inf), np.zeros(confidences)]
    high = np.r_[np.ones(2 * keypoints), np.full(sizes.nv, np.inf), np.ones(confidences)]
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def _check_probe_frame(detector: OnnxDetector, path: Path) -> None:
    """Refuses a detector whose outputs on a black frame are not finite (finite weights can still
    overflow, and NaN keypoints would fall outside the observation space on every step), or not
    the K keypoints its card says."""
    keypoints, confidence = detector(np.zeros((1, *detector.frame_shape), dtype=np.uint8))
    k = detector.config.keypoints
    if keypoints.shape != (1, k, 2) or confidence.shape != (1, k):
        raise weights.WeightsError(
            f"{path}: the detector's graph gives keypoints {keypoints.shape}, not the {k} its card says; "
            "save the detector again"
        )
    if not (np.isfinite(keypoints).all() and np.isfinite(confidence).all()):
        raise weights.WeightsError(
            f"{path}: NaN or infinite keypoints on a black frame: train the detector again, or use other weights"
        )


class LearnedKeypoints(ObservationProvider):
    """Keypoints of an unsupervised detector (``kpbench.detector`` trains them) and all joint velocities."""

    name = "learned-kp"
    needs_frame = True
    needs_weights = True

    def __init__(self, robot: Robot, task: TaskSpec, weights_folder: str | None = None) -> None:
        from kpbench.observations.onnx_detector import OnnxDetector

        path = Path(weights_folder) if weights_folder is not None else weights.shipped(task.weights_sha256)
        digest = weights.weights_sha256(path)
        if digest != task.weights_sha256:
            raise weights.WeightsError(
                f"{path}: weights sha256 {digest[:12]} are not the {str(task.weights_sha256)[:12]} that {task.id} "
                "pins; reinstall kpbench, or pass weights=FOLDER to use your own"
            )
        self.card, config = weights.read_card(path)
        if config.frame_shape != task.render.frame_shape:
            raise weights.WeightsError(
                f"{path}: the detector reads {config.frame_shape} frames, {task.id} renders "
                f"{task.render.frame_shape}; train one on this task's frames"
            )
        self.detector = OnnxDetector.from_graph(graphs.detector_graph(path, digest, config), config)
        _check_probe_frame(self.detector, path)
        self.num_keypoints = config.keypoints
        super().__init__(robot, task, weights_folder)

    @classmethod
    def space_for(cls, task: TaskSpec, sizes: Sizes) -> spaces.Box:
        """The space with the shipped pinned weights' K (read from their card, without torch)."""
        keypoints = weights.card(weights.shipped(task.weights_sha256))["config"]["keypoints"]
        return _space(task, sizes, keypoints)

    def make_space(self) -> spaces.Box:
        return _space(self.task, self.robot.sizes, self.num_keypoints)

    def observe(self, view: StepView) -> np.ndarray:
        return self.observe_batch([view])[0]

    def observe_batch(self, views: Sequence[StepView]) -> np.ndarray:
        keypoints, confidence = self.detector(np.stack([view.frame for view in views]))
        # An expectation over the grid lies within [-1, 1]; float rounding can overshoot it by 1e-7.
        keypoints = np.clip(keypoints.reshape(len(views), -1), -1.0, 1.0)
        parts = [keypoints, np.stack([view.state[self.robot.velocity_slice] for view in views])]
        if self.task.include_confidence:
            parts.append(confidence)
        return np.concatenate(parts, axis=1, dtype=np.float32)

    def keypoints_2d(self, observation: np.ndarray) -> np.ndarray:
        keypoints = np.asarray(observation[: 2 * self.num_keypoints]).reshape(self.num_keypoints, 2)
        return camera.normalized_to_pixels(keypoints, self.robot.width)

    @classmethod
    def with_weights(cls, task: TaskSpec, folder: str) -> TaskSpec:
        return dataclasses.replace(task, weights_sha256=weights.weights_sha256(folder))

    @classmethod
    def with_confidence(cls, task: TaskSpec) -> TaskSpec:
        return dataclasses.replace(task, include_confidence=True)
