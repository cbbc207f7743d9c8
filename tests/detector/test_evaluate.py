import numpy as np
import torch

from kpbench.detector import evaluate
from kpbench.detector.model import DetectorConfig, KeypointDetector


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
