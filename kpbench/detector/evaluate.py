"""Keypoint quality, which the study could not measure: how well a linear map from the learned
keypoints predicts the true ones, always beside three controls on the same split.

Protocol (Jakab et al. 2018, Thewlis et al. 2017): least squares with a bias term, no
regularization, from the flattened learned keypoints to the true 2D keypoints, fitted on the
train split; the error on the test split is the mean Euclidean pixel distance, as % of the image
width. Controls: (a) the mean pose of the train split, (b) the same architecture with random,
untrained weights, (c) PCA-20 of the 16x16-downsampled frame: an unstructured linear code of
the same size. An absolute number says little: a near-still robot makes the mean pose look good.

On frames of other distributions (a policy's rollouts, held-out backgrounds) ``cross_fitted``
fits and tests within the frames, on disjoint episodes. ``coverage`` says, per true keypoint, how
far the nearest learned keypoint is: whether feet and head have a keypoint of their own.
``off_body`` says, per learned keypoint, how far it is from the body (on black frames, where the
body is every pixel that is not black): whether it sits on the robot or floats beside it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import cv2
import numpy as np
import torch

from kpbench.camera import normalized_to_pixels
from kpbench.datasets.reader import KeypointFrames
from kpbench.detector.silhouette import THRESHOLD
from kpbench.errors import InvalidArgumentError
from kpbench.observations.network import DetectorConfig, KeypointDetector

PCA_COMPONENTS = 20
# Still and moving frames are the lowest and highest quarters of true motion: a robot's typical
# motion per frame differs tenfold between domains (cheetah 0.25 px, walker 1.6 px, median).
STILL_QUANTILE, MOVING_QUANTILE = 0.25, 0.75


@dataclasses.dataclass
class Split:
    frames: np.ndarray  # (N, H, W, 3) uint8
    true: np.ndarray  # (N, J, 2) pixels
    episode: np.ndarray
    step: np.ndarray
    temporal: np.ndarray  # frames that follow their predecessor in time (not random poses)
    source: np.ndarray  # index of the frame's source in the dataset's ``sources``
    qpos: np.ndarray
    qvel: np.ndarray
    background: str | None = None  # the dataset's, where it records one

    @classmethod
    def load(cls, path, split: str) -> Split:
        """The frames, true keypoints and episode layout of ``split`` of the dataset at ``path``."""
        frames = KeypointFrames(path, split)
        batch = frames.batch(np.arange(len(frames)))
        sources = frames.info()["sources"]
        temporal = np.array([not sources[s].startswith("pose") for s in batch["source"]])
        return cls(
            batch["frame"],
            batch["keypoints_2d"],
            batch["episode"],
            batch["step"],
            temporal,
            batch["source"],
            batch["qpos"],
            batch["qvel"],
            frames.info().get("background"),
        )

    def folds(self) -> np.ndarray:
        """Two halves of the episodes, balanced within each source: True for the first half."""
        first = np.zeros(len(self.episode), dtype=bool)
        for source in np.unique(self.source):
            episodes = np.unique(self.episode[self.source == source])
            first |= np.isin(self.episode, episodes[::2]) & (self.source == source)
        return first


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


def jitter(keypoints: np.ndarray, split: Split, width: int) -> dict[str, float]:
    """Mean frame-to-frame motion of the learned keypoints (pixels) over consecutive frames of the
    same rollout, when the robot is still (lowest quarter of true motion) and when it moves (top
    quarter), beside the true keypoints' motion in the same frames."""
    pixels = normalized_to_pixels(keypoints, width)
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


def coverage(keypoints: np.ndarray, true: np.ndarray, width: int) -> np.ndarray:
    """Per true keypoint, the median over frames of its distance to the nearest learned keypoint,
    % of width: whether a learned keypoint sits on the foot, not only whether a linear map can
    read the foot's position from all of them."""
    pixels = normalized_to_pixels(keypoints, width)
    distance = np.linalg.norm(true[:, :, None, :] - pixels[:, None, :, :], axis=-1)  # (N, J, K)
    return np.median(distance.min(axis=-1), axis=0) / width * 100


# A keypoint further than this from every body pixel (% of width; 3.8 px of 128) is off the body in
# that frame: beyond an anti-aliased edge and the spread of a soft-argmax over a thin limb (the
# silhouette prior lets keypoints lie within 2.5%). The v2 cheetah's four floating keypoints sit at
# medians of 9-16%. A keypoint whose median is beyond it stays off the body.
OFF_BODY_PCT = 3.0


def off_body(keypoints: np.ndarray, frames: np.ndarray) -> dict[str, list[float]]:
    """Per learned keypoint, on black-background frames: the median over frames of its distance
    to the nearest body pixel (% of width; 0 on the body), and the fraction of frames in which it
    is more than ``OFF_BODY_PCT`` away. The body is every pixel whose brightest channel exceeds the
    silhouette priors' threshold."""
    width = frames.shape[2]
    pixels = np.clip(np.rint(normalized_to_pixels(keypoints, width)).astype(int), 0, width - 1)
    distances = np.empty(keypoints.shape[:2])
    for i, frame in enumerate(frames):
        background = (frame.max(axis=-1) <= THRESHOLD * 255).astype(np.uint8)
        if not background.all():  # distance from each background pixel to the nearest body pixel
            field = cv2.distanceTransform(background, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
            distances[i] = field[pixels[i, :, 1], pixels[i, :, 0]]
        else:
            distances[i] = np.nan  # no body in view
    percent = distances / width * 100
    seen = ~np.isnan(percent[:, 0])
    return {
        "median_pct": np.median(percent[seen], axis=0).round(3).tolist(),
        "fraction_off": (percent[seen] > OFF_BODY_PCT).mean(axis=0).round(4).tolist(),
    }


def _untrained(detector: KeypointDetector, seed: int) -> KeypointDetector:
    torch.manual_seed(seed)
    return KeypointDetector(DetectorConfig(**{**dataclasses.asdict(detector.config), "conditional": False}))


def _small(frames: np.ndarray) -> np.ndarray:
    return frames.reshape(len(frames), 16, 8, 16, 8, 3).mean(axis=(2, 4)).reshape(len(frames), -1) / 255


class _Coder:
    """Each method's code of a split's frames, computed once per split: the detector's keypoints
    and confidences, the untrained detector's keypoints, and the 16x16 frames PCA works on."""

    def __init__(self, detector: KeypointDetector, seed: int) -> None:
        self.detector, self.untrained = detector, _untrained(detector, seed)
        self._codes: dict[int, dict[str, np.ndarray]] = {}

    def __call__(self, split: Split) -> dict[str, np.ndarray]:
        if id(split) not in self._codes:
            keypoints, confidence = detect(self.detector, split.frames)
            self._codes[id(split)] = {
                "detector": keypoints,
                "confidence": confidence,
                "random_init": detect(self.untrained, split.frames)[0],
                "small": _small(split.frames),
            }
        return self._codes[id(split)]


def _errors(fit: dict, fit_true: np.ndarray, test: dict, test_true: np.ndarray, width: int) -> dict[str, np.ndarray]:
    """Per-keypoint error of each method, its linear map fitted on ``fit`` (codes from a
    ``_Coder``, or rows of them) and tested on ``test``."""
    mean = fit["small"].mean(axis=0)
    _, _, vt = np.linalg.svd(fit["small"] - mean, full_matrices=False)
    basis = vt[:PCA_COMPONENTS].T
    codes = {
        "detector": (fit["detector"], test["detector"]),
        "mean_pose": (np.zeros((len(fit_true), 0)), np.zeros((len(test_true), 0))),
        "random_init": (fit["random_init"], test["random_init"]),
        "pca20": ((fit["small"] - mean) @ basis, (test["small"] - mean) @ basis),
    }
    return {name: regression_error(a, fit_true, b, test_true, width) for name, (a, b) in codes.items()}


def _summary(errors: dict[str, np.ndarray]) -> dict[str, Any]:
    return {
        "error_pct_of_width": {name: float(e.mean()) for name, e in errors.items()},
        "per_keypoint_pct": {name: e.round(3).tolist() for name, e in errors.items()},
    }


def _off_body_entry(keypoints: np.ndarray, split: Split) -> dict[str, Any]:
    """``{"off_body": off_body(...)}`` on black frames; nothing elsewhere (no silhouette there)."""
    return {"off_body": off_body(keypoints, split.frames)} if split.background == "black" else {}


def evaluate(
    detector: KeypointDetector, train: Split, test: Split, seed: int = 0, coder: _Coder | None = None
) -> dict[str, Any]:
    """The quality report on ``test``, the linear maps fitted on ``train``: error % of width
    (overall and per true keypoint) of the detector and the three controls, coverage, jitter, and
    held-out reconstruction loss."""
    width = train.frames.shape[2]
    coder = coder or _Coder(detector, seed)
    fit, tested = coder(train), coder(test)
    return {
        **_summary(_errors(fit, train.true, tested, test.true, width)),
        "coverage_pct": coverage(tested["detector"], test.true, width).round(3).tolist(),
        **_off_body_entry(tested["detector"], test),
        "jitter": jitter(tested["detector"], test, width),
        "mean_confidence": float(tested["confidence"].mean()),
        "heldout_reconstruction_loss": reconstruction_loss(detector, test),
        "test_frames": len(test.true),
        "train_frames": len(train.true),
    }


def cross_fitted(
    detector: KeypointDetector, split: Split, seed: int = 0, coder: _Coder | None = None
) -> dict[str, Any]:
    """The quality report on frames of another distribution (a policy's, a held-out
    background's), the linear maps fitted on half of its episodes (of each source) and tested on
    the other half, both ways round: how well the keypoints carry the pose there, whatever the
    training data's pose distribution. Errors are the mean of the two folds; coverage and jitter
    use every frame."""
    width = split.frames.shape[2]
    fold = split.folds()
    if fold.all() or not fold.any():
        raise InvalidArgumentError("cross-fitting needs frames from at least two episodes")
    codes = (coder or _Coder(detector, seed))(split)
    folds = []
    for fit, test in ((fold, ~fold), (~fold, fold)):
        rows = ({name: c[fit] for name, c in codes.items()}, {name: c[test] for name, c in codes.items()})
        folds.append(_errors(rows[0], split.true[fit], rows[1], split.true[test], width))
    errors = {name: (folds[0][name] + folds[1][name]) / 2 for name in folds[0]}
    return {
        **_summary(errors),
        "coverage_pct": coverage(codes["detector"], split.true, width).round(3).tolist(),
        **_off_body_entry(codes["detector"], split),
        "jitter": jitter(codes["detector"], split, width),
        "mean_confidence": float(codes["confidence"].mean()),
        "frames": len(split.true),
        "episodes": len(np.unique(split.episode)),
    }


# The quality bar (issue 4): a detector's error at most these fractions of the controls'.
BAR = {"pca20": 0.5, "mean_pose": 0.25}


def meets_bar(report: dict[str, Any]) -> bool:
    """Whether the detector's error is within ``BAR`` of every control in ``report``."""
    errors = report["error_pct_of_width"]
    return all(errors["detector"] <= fraction * errors[control] for control, fraction in BAR.items())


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


def quality(detector: KeypointDetector, dataset, splits: dict[str, Any] | None = None, test=None, seed: int = 0):
    """The full quality report. ``"test"``: ``dataset``'s test split (or all of the file
    ``test``), the linear maps fitted on ``dataset``'s train split. For each of ``splits`` (name
    -> dataset file, all of it), two rows: ``name``, with the same maps (does one linear readout
    serve these frames too?), and ``"name (cross-fitted)"`` (do the keypoints carry the pose
    there, for a readout fitted there?)."""
    train, coder = Split.load(dataset, "train"), _Coder(detector, seed)
    test_split = Split.load(test, "all") if test is not None else Split.load(dataset, "test")
    report = {"test": evaluate(detector, train, test_split, coder=coder)}
    for name, path in (splits or {}).items():
        frames = Split.load(path, "all")
        report[name] = evaluate(detector, train, frames, coder=coder)
        report[f"{name} (cross-fitted)"] = cross_fitted(detector, frames, coder=coder)
    return report


def table(report: dict[str, dict[str, Any]], keypoint_names: list[str] | None = None) -> str:
    """The report as the terminal shows it: a row per split, then coverage per true keypoint."""
    header = (
        f"{'split':30} {'detector':>8} {'mean pose':>9} {'random':>7} {'PCA-20':>7} {'÷PCA':>5} {'÷mean':>6} "
        f"{'bar':>4} {'worst coverage':>15}"
    )
    lines = [header, "-" * len(header)]
    for name, r in report.items():
        e = r["error_pct_of_width"]
        worst = int(np.argmax(r["coverage_pct"]))
        label = keypoint_names[worst] if keypoint_names else f"#{worst}"
        lines.append(
            f"{name:30} {e['detector']:8.2f} {e['mean_pose']:9.2f} {e['random_init']:7.2f} {e['pca20']:7.2f} "
            f"{e['detector'] / e['pca20']:5.2f} {e['detector'] / e['mean_pose']:6.2f} "
            f"{'yes' if meets_bar(r) else 'no':>4} {r['coverage_pct'][worst]:6.2f} {label:>8}"
        )
    lines.append(
        "error: % of width of the least-squares map to the true keypoints; bar: <= 0.5 x PCA-20 and <= 0.25 x mean "
        "pose; coverage: median distance of a true keypoint to its nearest learned one, % of width"
    )
    names = keypoint_names or [f"#{j}" for j in range(len(next(iter(report.values()))["coverage_pct"]))]
    lines.append("")
    lines.append(f"{'coverage %':30} " + " ".join(f"{n[:9]:>9}" for n in names))
    for name, r in report.items():
        if not name.endswith("(cross-fitted)"):  # the same frames as the row above
            lines.append(f"{name:30} " + " ".join(f"{c:9.2f}" for c in r["coverage_pct"]))
    off = {name: r["off_body"] for name, r in report.items() if "off_body" in r and not name.endswith("(cross-fitted)")}
    if off:
        keypoints = len(next(iter(off.values()))["fraction_off"])
        lines.append("")
        lines.append(f"{'frames off the body (black)':30} " + " ".join(f"{f'kp{k}':>6}" for k in range(keypoints)))
        for name, entry in off.items():
            lines.append(f"{name:30} " + " ".join(f"{f:6.2f}" for f in entry["fraction_off"]))
        lines.append(f"off the body: more than {OFF_BODY_PCT:g}% of width from every non-black pixel")
    return "\n".join(lines)
