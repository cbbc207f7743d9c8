import pytest
import torch

from kpbench.observations.network import DetectorConfig, KeypointDetector, gaussian_maps, spatial_softmax


def test_spatial_softmax_expectation_on_a_hand_made_heatmap():
    heatmaps = torch.full((1, 2, 32, 32), -1e4)
    heatmaps[0, 0, 8, 24] = 0.0  # all mass on row 8, column 24
    heatmaps[0, 1, 4, 4] = heatmaps[0, 1, 4, 6] = 0.0  # split evenly between two cells of row 4
    keypoints, confidence, probabilities = spatial_softmax(heatmaps)
    cell = 2 / 31  # [-1, 1] over 32 cells
    torch.testing.assert_close(keypoints[0, 0], torch.tensor([-1 + 24 * cell, -1 + 8 * cell]))
    torch.testing.assert_close(keypoints[0, 1], torch.tensor([-1 + 5 * cell, -1 + 4 * cell]))
    torch.testing.assert_close(probabilities.sum(dim=(2, 3)), torch.ones(1, 2))
    assert confidence[0, 0] == pytest.approx(1.0) and confidence[0, 1] == pytest.approx(1.0)
    flat, _, _ = spatial_softmax(torch.zeros(1, 1, 32, 32))
    torch.testing.assert_close(flat[0, 0], torch.zeros(2), atol=1e-6, rtol=0)


def test_gaussian_maps_peak_on_their_keypoints():
    keypoints = torch.tensor([[[-1.0, -1.0], [1.0, 1.0], [0.0, -1.0]]])
    maps = gaussian_maps(keypoints, sigma=0.1, size=33)
    for k, (row, column) in enumerate([(0, 0), (32, 32), (0, 16)]):
        assert divmod(int(maps[0, k].argmax()), 33) == (row, column)
        assert float(maps[0, k, row, column]) == pytest.approx(1.0)
    assert float(maps[0, 0, 32, 32]) < 1e-6


@pytest.mark.parametrize("config", [DetectorConfig(), DetectorConfig(conditional=True, keypoints=4)])
def test_shapes(config):
    detector = KeypointDetector(config)
    frames = torch.randint(0, 255, (3, 128, 128, 3), dtype=torch.uint8)
    keypoints, confidence = detector(frames)
    assert keypoints.shape == (3, config.keypoints, 2) and confidence.shape == (3, config.keypoints)
    assert keypoints.abs().max() <= 1 and ((confidence >= 0) & (confidence <= 1)).all()
    reconstruction = detector.reconstruct(frames, frames if config.conditional else None)
    assert reconstruction.shape == detector.target(frames).shape == (3, 3, 64, 64)


def test_vgg_arch_and_bad_configs():
    keypoints, _ = KeypointDetector(DetectorConfig(arch="vgg", keypoints=3))(
        torch.zeros(1, 128, 128, 3, dtype=torch.uint8)
    )
    assert keypoints.shape == (1, 3, 2)
    with pytest.raises(ValueError, match="arch"):
        DetectorConfig(arch="resnet")
    with pytest.raises(ValueError, match="appearance"):
        KeypointDetector(DetectorConfig(conditional=True)).reconstruct(torch.zeros(1, 128, 128, 3, dtype=torch.uint8))
