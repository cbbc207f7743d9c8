"""The ``learned-kp`` observation: the K keypoints a detector finds in the frame, (x, y) in
[-1, 1], then the joint velocities (10 x 2 + 9 = 29 dims with the shipped detectors), then, with
``include_confidence=True``, the K confidences (39 dims).

Shipped detectors live in ``shipped/{domain}-{black|textured}/`` beside this file; which one a
background uses is ``Background.detector``. Each task version pins the sha256 of its weights
(``registry.VERSIONS``), so retrained weights are a new task version and old results stay
comparable. Torch is imported only when a learned-kp env is made.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from gymnasium import spaces

from kpbench import registry
from kpbench.backgrounds import BACKGROUNDS
from kpbench.errors import KpbenchError
from kpbench.observations import ObservationProvider, StepView, register_provider
from kpbench.robot import Robot

SHIPPED = Path(__file__).with_name("shipped")
WEIGHTS_FILE = "detector.safetensors"


def shipped_detector(domain: str, background: str, sha256: str | None = None) -> Path:
    """The folder of the detector that kpbench ships for ``domain`` seen on ``background``: the
    newest, or the one whose weights have ``sha256`` (older task versions' weights stay shipped,
    in ``{domain}-{family}-v{N}/``, so their tasks keep loading)."""
    name = f"{domain}-{BACKGROUNDS[background].detector}"
    if sha256 is not None:
        for folder in sorted(SHIPPED.glob(f"{name}-v*")):
            if (folder / WEIGHTS_FILE).is_file() and weights_sha256(folder) == sha256:
                return folder
    return SHIPPED / name


def weights_sha256(detector: str | Path) -> str:
    """sha256 of a detector's weights file (``detector`` is its folder or the file)."""
    path = Path(detector)
    path = path / WEIGHTS_FILE if path.is_dir() else path
    if not path.is_file():
        raise KpbenchError(f"{detector}: no detector weights there (expected a folder with {WEIGHTS_FILE})")
    return hashlib.sha256(path.read_bytes()).hexdigest()


class LearnedKeypoints(ObservationProvider):
    """Keypoints of an unsupervised detector (``kpbench.detector``) and all joint velocities."""

    name = "learned-kp"
    needs_frame = True
    needs_detector = True

    def __init__(self, robot: Robot, task: registry.TaskSpec, detector: str | None = None) -> None:
        from kpbench.detector import weights  # imports torch

        path = Path(detector) if detector is not None else shipped_detector(task.domain, task.background, task.detector)
        digest = weights_sha256(path)
        if digest != task.detector:
            raise weights.WeightsError(
                f"{path}: weights sha256 {digest[:12]} are not the {str(task.detector)[:12]} that {task.id} pins; "
                "reinstall kpbench, or pass detector=FOLDER to use your own"
            )
        from kpbench.detector.inference import OnnxDetector

        torch_detector, self.card = weights.load(path)
        self.detector = OnnxDetector(torch_detector)
        self.num_keypoints = torch_detector.config.keypoints
        super().__init__(robot, task, detector)

    def make_space(self) -> spaces.Box:
        k, confidences = self.num_keypoints, self.num_keypoints if self.task.include_confidence else 0
        low = np.r_[np.full(2 * k, -1.0), np.full(self.robot.nv, -np.inf), np.zeros(confidences)]
        high = np.r_[np.ones(2 * k), np.full(self.robot.nv, np.inf), np.ones(confidences)]
        return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)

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
        return (keypoints + 1) / 2 * (self.robot.width - 1)

    @classmethod
    def with_detector(cls, task: registry.TaskSpec, detector: str) -> registry.TaskSpec:
        return dataclasses.replace(task, detector=weights_sha256(detector))

    @classmethod
    def with_confidence(cls, task: registry.TaskSpec) -> registry.TaskSpec:
        return dataclasses.replace(task, include_confidence=True)


register_provider(LearnedKeypoints)
registry.rebuild()
