"""Keypoint quality, which the study could not measure: how well a linear map from the learned
keypoints predicts the true ones, always beside three controls on the same split.

Protocol (Jakab et al. 2018, Thewlis et al. 2017): least squares with a bias term, no
regularization, from the flattened learned keypoints to the true 2D keypoints, fitted on the
train split; the error on the test split is the mean Euclidean pixel distance, as % of the image
width. Controls: (a) the mean pose of the train split, (b) the same architecture with random,
untrained weights, (c) PCA-20 of the 16x16-downsampled frame: an unstructured linear code of
the same size. An absolute number says little: a near-still robot makes the mean pose look good.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

from kpbench.datasets.reader import KeypointFrames
from kpbench.detector.model import DetectorConfig, KeypointDetector

PCA_COMPONENTS = 20
# Still and moving frames are the lowest and highest quarters of true motion: a robot's typical
# motion per frame differs tenfold between domains (cheetah 0.25 px, walker 1.6 px, median).
STILL_QUANTILE, MOVING_QUANTILE = 0.25, 0.75


@dataclasses.dataclass
class Split:
    frames: np.ndarray  # (N, 128, 128, 3) uint8
    true: np.ndarray  # (N, J, 2) pixels
    episode: np.ndarray
    step: np.ndarray
    temporal: np.ndarray  # frames that follow their predecessor in time (not random poses)

    @classmethod
    def load(cls, path, split: str) -> Split:
        frames = KeypointFrames(path, split)
        batch = frames.batch(np.arange(len(frames)))
        sources = frames.info()["sources"]
        temporal = np.array([not sources[s].startswith("pose") for s in batch["source"]])
        return cls(batch["frame"], batch["keypoints_2d"], batch["episode"], batch["step"], temporal)


def regression_error(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray, width: int):
    """Per-true-keypoint mean error on the test split, % of width, of the least-squares fit."""
    design = np.c_[train_x.reshape(len(train_x), -1), np.ones(len(train_x))]
    weights, *_ = np.linalg.lstsq(design, train_y.reshape(len(train_y), -1), rcond=None)
    predicted = np.c_[test_x.reshape(len(test_x), -1), np.ones(len(test_x))] @ weights
    distance = np.linalg.norm(predicted.reshape(test_y.shape) - test_y, axis=-1)
    return distance.mean(axis=0) / width * 100


@torch.no_grad()
def detect(detector: KeypointDetector, frames: np.ndarray, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (N, K, 2) in [-1, 1] and confidences (N, K) of uint8 frames."""
    detector.eval()
    out = [detector(torch.from_numpy(frames[i : i + batch])) for i in range(0, len(frames), batch)]
    return torch.cat([k for k, _ in out]).numpy(), torch.cat([c for _, c in out]).numpy()


def pca_codes(train: np.ndarray, test: np.ndarray, components: int = PCA_COMPONENTS) -> tuple[np.ndarray, np.ndarray]:
    def small(frames):
        return frames.reshape(len(frames), 16, 8, 16, 8, 3).mean(axis=(2, 4)).reshape(len(frames), -1) / 255

    a, b = small(train), small(test)
    mean = a.mean(axis=0)
    _, _, vt = np.linalg.svd(a - mean, full_matrices=False)
    basis = vt[:components].T
    return (a - mean) @ basis, (b - mean) @ basis


def jitter(keypoints: np.ndarray, split: Split, width: int) -> dict[str, float]:
    """Mean frame-to-frame motion of the learned keypoints (pixels) over consecutive frames of the
    same rollout, when the robot is still (lowest quarter of true motion) and when it moves (top
    quarter), beside the true keypoints' motion in the same frames."""
    pixels = (keypoints + 1) / 2 * (width - 1)
    follows = split.temporal[1:] & (split.episode[1:] == split.episode[:-1]) & (split.step[1:] == split.step[:-1] + 1)
    learned = np.linalg.norm(np.diff(pixels, axis=0), axis=-1).mean(axis=-1)[follows]
    true = np.linalg.norm(np.diff(split.true, axis=0), axis=-1).mean(axis=-1)[follows]
    if not follows.any():
        nan = float("nan")
        return {"still_px": nan, "still_true_px": nan, "moving_px": nan, "moving_true_px": nan, "pairs": 0}
    still = true <= np.quantile(true, STILL_QUANTILE)
    moving = true >= np.quantile(true, MOVING_QUANTILE)
    return {
        "still_px": float(learned[still].mean()),
        "still_true_px": float(true[still].mean()),
        "moving_px": float(learned[moving].mean()),
        "moving_true_px": float(true[moving].mean()),
        "pairs": int(follows.sum()),
    }


def evaluate(detector: KeypointDetector, train: Split, test: Split, seed: int = 0) -> dict[str, Any]:
    """The quality report: error % of width (overall and per true keypoint) of the detector and
    the three controls, jitter, and held-out reconstruction loss."""
    width = train.frames.shape[2]
    learned_train, _ = detect(detector, train.frames)
    learned_test, confidence = detect(detector, test.frames)
    torch.manual_seed(seed)
    untrained = KeypointDetector(DetectorConfig(**{**dataclasses.asdict(detector.config), "conditional": False}))
    random_train, _ = detect(untrained, train.frames)
    random_test, _ = detect(untrained, test.frames)
    pca_train, pca_test = pca_codes(train.frames, test.frames)
    empty_train, empty_test = np.zeros((len(train.true), 0)), np.zeros((len(test.true), 0))
    errors = {
        "detector": regression_error(learned_train, train.true, learned_test, test.true, width),
        "mean_pose": regression_error(empty_train, train.true, empty_test, test.true, width),
        "random_init": regression_error(random_train, train.true, random_test, test.true, width),
        "pca20": regression_error(pca_train, train.true, pca_test, test.true, width),
    }
    return {
        "error_pct_of_width": {name: float(e.mean()) for name, e in errors.items()},
        "per_keypoint_pct": {name: e.round(3).tolist() for name, e in errors.items()},
        "jitter": jitter(learned_test, test, width),
        "mean_confidence": float(confidence.mean()),
        "heldout_reconstruction_loss": reconstruction_loss(detector, test),
        "test_frames": len(test.true),
        "train_frames": len(train.true),
    }


@torch.no_grad()
def reconstruction_loss(detector: KeypointDetector, split: Split, batch: int = 128) -> float:
    """Mean squared error of the decoder on ``split`` (appearance from the episode's first frame
    for a conditional detector)."""
    detector.eval()
    total, count = 0.0, 0
    first = {}
    for i, e in enumerate(split.episode):
        first.setdefault(int(e), i)
    for start in range(0, len(split.frames), batch):
        frames = torch.from_numpy(split.frames[start : start + batch])
        appearance = None
        if detector.config.conditional:
            rows = [first[int(e)] for e in split.episode[start : start + batch]]
            appearance = torch.from_numpy(split.frames[rows])
        loss = ((detector.reconstruct(frames, appearance) - detector.target(frames)) ** 2).mean()
        total += float(loss) * len(frames)
        count += len(frames)
    return total / count
