import json
import math

import pytest

from kpbench.detector import weights
from kpbench.detector.model import DetectorConfig
from kpbench.detector.train import learning_rate, train


def test_learning_rate_schedules():
    assert learning_rate(1e-3, "constant", 500, 1000) == 1e-3
    assert math.isclose(learning_rate(1e-3, "cosine", 0, 1000), 1e-3)
    assert math.isclose(learning_rate(1e-3, "cosine", 999, 1000), 1e-4)
    middle = learning_rate(1e-3, "cosine", 500, 1000)
    assert 1e-4 < middle < 1e-3 and math.isclose(middle, 5.5e-4, rel_tol=0.01)
    with pytest.raises(ValueError, match="lr schedule 'linear' is not one of"):
        learning_rate(1e-3, "linear", 0, 10)


def test_a_short_run_lowers_the_loss_resumes_and_writes_a_card(small_dataset, tmp_path):
    out = tmp_path / "run"
    config = DetectorConfig(keypoints=6, conditional=True)
    before = train(small_dataset, out, config, steps=1, batch_size=8, lr=1e-3, eval_every=1, progress=False)
    first_loss = before["quality"]["heldout_reconstruction_loss"]
    after = train(small_dataset, out, config, steps=60, batch_size=8, lr=1e-3, eval_every=60, progress=False)
    assert after["quality"]["heldout_reconstruction_loss"] < first_loss
    card = json.loads((out / weights.CONFIG).read_text())
    assert card["dataset"]["name"] == "small" and len(card["dataset"]["sha256"]) == 64
    assert set(card["quality"]["error_pct_of_width"]) == {"detector", "mean_pose", "random_init", "pca20"}
    assert weights.load_checkpoint(out / "checkpoint.pt")["step"] == 60  # resumed from step 1
    assert (out / "overlays.png").exists() and (out / "reconstructions.png").exists()
    assert any((out / "tensorboard").iterdir())
    detector, _ = weights.load(out)
    assert detector.config == config


def test_episode_video(tmp_path):
    import cv2

    from kpbench.detector import pictures
    from kpbench.detector.model import KeypointDetector

    out = tmp_path / "episode.mp4"
    pictures.episode_video(KeypointDetector(DetectorConfig()), "cheetah-pixels", out, steps=9)
    assert int(cv2.VideoCapture(str(out)).get(cv2.CAP_PROP_FRAME_COUNT)) == 10


def test_rotate_moves_a_point_where_its_matrix_says():
    import torch

    from kpbench.detector.train import rotate

    image = torch.zeros(1, 3, 65, 65)
    image[0, :, 16, 48] = 1.0  # row 16, column 48: (x, y) = (0.5, -0.5) in [-1, 1] units
    rotated, moves = rotate(image, torch.tensor([math.pi / 2]))
    row, column = divmod(int(rotated[0, 0].argmax()), 65)
    found = torch.tensor([column / 32 - 1, row / 32 - 1])
    expected = moves[0] @ torch.tensor([0.5, -0.5])
    torch.testing.assert_close(found, expected, atol=1e-5, rtol=0)
    assert not torch.allclose(expected, torch.tensor([0.5, -0.5]))
