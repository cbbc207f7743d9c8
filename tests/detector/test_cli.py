import json

import torch

from kpbench.cli import main
from kpbench.detector import weights


def test_train_records_the_command_that_reproduces_it_from_its_options(small_dataset, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the dataset lies outside it: recorded by its name; the run inside
    args = ["--dataset", str(small_dataset), "--out", str(tmp_path / "run"), "--steps", "2", "--keypoints", "3"]
    args += ["--batch-size", "4", "--eval-every", "2", "--lr", "0.001", "--threads", "1", "--conditional"]
    threads = torch.get_num_threads()
    assert main(["detector", "train", *args]) == 0
    assert torch.get_num_threads() == threads  # --threads 1 held for the training only
    assert "wrote" in capsys.readouterr().out
    training = json.loads((tmp_path / "run" / weights.CONFIG).read_text())["training"]
    assert training["command"] == (
        "kpbench detector train --dataset small.h5 --out run --conditional --keypoints 3 --steps 2 "
        "--batch-size 4 --lr 0.001 --eval-every 2 --threads 1"
    )
    assert training["config"]["keypoints"] == 3 and training["config"]["dataset"] == "small.h5"
    assert {"steps", "batch_size", "lr", "lr_schedule", "seed", "seconds", "frames_per_second"} <= set(training)


def test_a_bad_training_option_is_one_line_and_exit_2(small_dataset, tmp_path, capsys):
    args = ["detector", "train", "--dataset", str(small_dataset), "--out", str(tmp_path), "--distill", "1"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("kpbench detector: error: distillation needs both") and len(err.splitlines()) == 1
    assert not any(tmp_path.iterdir())
