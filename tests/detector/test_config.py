import dataclasses

import pytest

from kpbench.detector.config import DetectorConfig, Recipe, TrainConfig
from kpbench.errors import InvalidArgumentError, KpbenchError


def test_a_recipe_refuses_half_a_distillation():
    with pytest.raises(ValueError, match="needs both a teacher and a weight"):
        Recipe(distill=1.0)
    with pytest.raises(ValueError, match="target 'sky'"):
        Recipe(target="sky")


def test_a_training_config_makes_its_recipe_and_model():
    run = TrainConfig("d.h5", "out", keypoints=6, conditional=True, sigma=0.2, separation=0.01, target="black")
    assert run.recipe() == Recipe(separation=0.01, target="black")
    assert run.detector_config() == DetectorConfig(keypoints=6, conditional=True, sigma=0.2)
    assert TrainConfig("d.h5", "out").detector_config() == DetectorConfig()
    assert TrainConfig("d.h5", "out", init="start").detector_config() is None  # a fine-tuning keeps its start's


@pytest.mark.parametrize(
    "change, message",
    [
        ({"distill": 1.0}, "needs both a teacher"),
        ({"target": "sky"}, "target 'sky'"),
        ({"keypoints": 0}, "keypoints must be >= 1"),
        ({"sigma": -0.1}, "sigma > 0"),
        ({"arch": "resnet"}, "arch 'resnet'"),
        ({"lr_schedule": "linear"}, "lr schedule 'linear'"),
        ({"eval_every": 0}, "--eval-every"),
        ({"batch_size": 0}, "--batch-size"),
        ({"steps": -1}, "--steps must be >= 0"),
    ],
)
def test_bad_options_are_refused_before_any_work(change, message):
    with pytest.raises(InvalidArgumentError, match=message) as error:
        TrainConfig("d.h5", "out", **change)
    assert isinstance(error.value, KpbenchError) and isinstance(error.value, ValueError)


def test_the_command_names_the_options_off_their_defaults(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = TrainConfig(str(tmp_path / "data" / "d.h5"), "/elsewhere/run", lr=5e-4, conditional=True, threads=1)
    assert run.command() == "kpbench detector train --dataset data/d.h5 --out run --conditional --lr 0.0005 --threads 1"
    assert run.describe() == {**dataclasses.asdict(run), "dataset": "data/d.h5", "out": "run"}
