import json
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


def _flip_a_byte(path, at: int) -> None:
    data = bytearray(path.read_bytes())
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))


def _record_sha256(folder) -> None:
    """Writes the file's present sha256 into its card, as if the card had been made for it."""
    config = folder / weights.CONFIG
    config.write_text(json.dumps({**json.loads(config.read_text()), "sha256": weights.weights_sha256(folder)}))


@pytest.mark.parametrize("at", [-1, 10])  # a weight, the header
def test_a_file_that_is_not_the_one_its_card_records_is_refused(tmp_path, at):
    weights.save(KeypointDetector(DetectorConfig(keypoints=5)), tmp_path)
    card_sha256 = weights.card(tmp_path)["sha256"]
    _flip_a_byte(tmp_path / weights.WEIGHTS, at)
    digest = weights.weights_sha256(tmp_path)
    with pytest.raises(weights.WeightsError, match=f"sha256 {digest[:12]} is not the {card_sha256[:12]} that its"):
        weights.load(tmp_path)


def test_a_corrupt_file_is_a_weights_error_even_with_a_matching_card(tmp_path):
    weights.save(KeypointDetector(DetectorConfig(keypoints=5)), tmp_path)
    _flip_a_byte(tmp_path / weights.WEIGHTS, 10)  # in the JSON header
    _record_sha256(tmp_path)
    with pytest.raises(weights.WeightsError, match="not a readable safetensors file"):
        weights.load(tmp_path)


def test_a_card_without_the_sha256_of_its_weights_is_refused(tmp_path):
    weights.save(KeypointDetector(DetectorConfig(keypoints=5)), tmp_path)
    config = tmp_path / weights.CONFIG
    config.write_text(json.dumps({k: v for k, v in json.loads(config.read_text()).items() if k != "sha256"}))
    with pytest.raises(weights.WeightsError, match="no sha256 of its weights"):
        weights.load(tmp_path)


def test_nan_weights_are_refused(tmp_path):
    detector = KeypointDetector(DetectorConfig(keypoints=5))
    with torch.no_grad():
        for parameter in detector.parameters():
            parameter.fill_(float("nan"))
    weights.save(detector, tmp_path)
    with pytest.raises(weights.WeightsError, match=r"NaN or infinite values in \d+ tensors"):
        weights.load(tmp_path)
