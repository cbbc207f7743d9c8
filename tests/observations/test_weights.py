import pickle

import pytest
import torch

from kpbench.observations import weights
from kpbench.observations.network import DetectorConfig, KeypointDetector


def test_round_trip_gives_identical_outputs(tmp_path):
    torch.manual_seed(1)
    detector = KeypointDetector(DetectorConfig(keypoints=5)).eval()
    weights.save(detector, tmp_path, {"note": "test"})
    loaded, card = weights.load(tmp_path)
    frames = torch.randint(0, 255, (4, 128, 128, 3), dtype=torch.uint8)
    with torch.no_grad():
        for a, b in zip(detector(frames), loaded(frames)):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert card["note"] == "test" and len(card["sha256"]) == 64 and card["config"]["keypoints"] == 5


class _Exploit:
    def __reduce__(self):
        return (print, ("code ran while loading",))


def test_a_pickle_containing_code_is_refused(tmp_path, capsys):
    path = tmp_path / "checkpoint.pt"
    with open(path, "wb") as handle:
        pickle.dump({"model": _Exploit()}, handle, protocol=2)
    with pytest.raises(weights.WeightsError, match="refused or unreadable checkpoint"):
        weights.load_checkpoint(path)
    assert "code ran" not in capsys.readouterr().out


def test_weights_that_do_not_fit_their_config(tmp_path):
    weights.save(KeypointDetector(DetectorConfig(keypoints=5)), tmp_path)
    config = tmp_path / weights.CONFIG
    config.write_text(config.read_text().replace('"keypoints": 5', '"keypoints": 7'))
    with pytest.raises(weights.WeightsError, match="not weights for its"):
        weights.load(tmp_path)
    with pytest.raises(weights.WeightsError, match="no such detector"):
        weights.load(tmp_path / "missing")
