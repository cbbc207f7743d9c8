import numpy as np
import torch

from kpbench.detector import evaluate
from kpbench.observations.network import DetectorConfig, KeypointDetector


class _Constant(KeypointDetector):
    """Outputs the same keypoints whatever the frame."""

    def forward(self, frames):
        keypoints = torch.linspace(-0.5, 0.5, 2 * self.config.keypoints).reshape(1, -1, 2)
        return keypoints.expand(len(frames), -1, -1), torch.ones(len(frames), self.config.keypoints)


def test_regression_recovers_a_linear_code_exactly():
    rng = np.random.default_rng(0)
    true = rng.uniform(0, 128, (200, 4, 2))
    code = true.reshape(200, -1) @ rng.normal(size=(8, 8)) + 3.0  # an invertible linear code
    error = evaluate.regression_error(code[:150], true[:150], code[150:], true[150:], 128)
    assert error.shape == (4,) and error.max() < 1e-6


def test_a_constant_detector_scores_as_the_mean_pose(small_dataset):
    train, test = evaluate.Split.load(small_dataset, "train"), evaluate.Split.load(small_dataset, "test")
    report = evaluate.evaluate(_Constant(DetectorConfig()), train, test)
    errors = report["error_pct_of_width"]
    assert abs(errors["detector"] - errors["mean_pose"]) < 1e-6
    assert errors["pca20"] < errors["mean_pose"]  # the frames do carry the pose
    assert len(report["per_keypoint_pct"]["detector"]) == 8
    jitter = report["jitter"]
    assert jitter["pairs"] > 0 and jitter["moving_px"] == 0 < jitter["moving_true_px"]  # constant: never moves
    assert jitter["still_true_px"] <= jitter["moving_true_px"]
    assert report["heldout_reconstruction_loss"] > 0


def test_coverage_is_the_median_distance_to_the_nearest_learned_keypoint():
    true = np.array([[[10.0, 10.0], [100.0, 50.0]]] * 3)  # (N=3, J=2, 2) pixels
    on_the_first = np.array([[[10.0, 10.0], [10.0, 10.0]]] * 3)
    learned = on_the_first / 127 * 2 - 1  # [-1, 1] keypoints exactly on true keypoint 0
    coverage = evaluate.coverage(learned, true, 128)
    assert coverage[0] < 1e-9 and abs(coverage[1] - np.hypot(90, 40) / 128 * 100) < 1e-9
    learned[1, 1] = np.array([100.0, 50.0]) / 127 * 2 - 1  # one frame of three covers keypoint 1: not the median
    assert abs(evaluate.coverage(learned, true, 128)[1] - coverage[1]) < 1e-9


def test_off_body_is_the_distance_to_the_nearest_non_black_pixel():
    frames = np.zeros((3, 128, 128, 3), dtype=np.uint8)
    frames[:, 60:70, 20:30] = 200  # the body: a 10 x 10 square
    frames[2] = 0  # a frame with no body in view is left out
    on, beside = np.array([25.0, 65.0]), np.array([69.0, 65.0])  # its centre; 40 px right of its last column
    keypoints = np.stack([np.stack([on, beside])] * 3) / 127 * 2 - 1
    report = evaluate.off_body(keypoints, frames)
    assert report["median_pct"][0] == 0 and report["fraction_off"] == [0, 1]
    assert abs(report["median_pct"][1] - 40 / 128 * 100) < 1e-6
    frames[:, 64, 60:80] = 1  # a dim pixel, at most the threshold: still background
    assert evaluate.off_body(keypoints, frames)["fraction_off"] == [0, 1]


def test_black_reports_say_where_keypoints_are_off_the_body_and_others_do_not(small_dataset):
    test = evaluate.Split.load(small_dataset, "test")
    report = evaluate.evaluate(_Constant(DetectorConfig()), evaluate.Split.load(small_dataset, "train"), test)
    assert ("off_body" in report) == (test.background == "black")
    test.background = "black" if test.background != "black" else "textured"
    flipped = evaluate.evaluate(_Constant(DetectorConfig()), evaluate.Split.load(small_dataset, "train"), test)
    assert ("off_body" in flipped) == (test.background == "black")
    entry = report.get("off_body") or flipped["off_body"]
    assert len(entry["fraction_off"]) == 10 and all(0 <= f <= 1 for f in entry["fraction_off"])


def test_cross_fitting_splits_each_source_s_episodes_in_halves(small_dataset):
    split = evaluate.Split.load(small_dataset, "all")
    fold = split.folds()
    for source in np.unique(split.source):
        episodes = np.unique(split.episode[split.source == source])
        first = np.unique(split.episode[fold & (split.source == source)])
        assert 0 < len(first) < len(episodes) or len(episodes) == 1
    assert not set(split.episode[fold]) & set(split.episode[~fold])  # no episode on both sides
    report = evaluate.cross_fitted(_Constant(DetectorConfig()), split)
    errors = report["error_pct_of_width"]
    assert abs(errors["detector"] - errors["mean_pose"]) < 1e-6 and report["episodes"] == len(np.unique(split.episode))
    assert len(report["coverage_pct"]) == 8 and not evaluate.meets_bar(report)


def test_the_bar_is_half_of_pca_and_a_quarter_of_the_mean_pose():
    def report(detector, pca, mean):
        return {"error_pct_of_width": {"detector": detector, "pca20": pca, "mean_pose": mean}}

    assert evaluate.meets_bar(report(2.0, 4.0, 8.0)) and not evaluate.meets_bar(report(2.1, 4.0, 20.0))
    assert not evaluate.meets_bar(report(2.0, 10.0, 7.9))
