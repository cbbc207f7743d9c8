import json

import cv2
import torch

from kpbench.cli import main
from kpbench.detector import bench
from kpbench.detector.config import DetectorConfig
from kpbench.observations import weights
from kpbench.observations.network import KeypointDetector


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


def test_the_eval_command_prints_every_split_and_writes_json(small_dataset, tmp_path, capsys):
    torch.manual_seed(0)
    weights.save(KeypointDetector(DetectorConfig(keypoints=4)), tmp_path / "d")
    out = tmp_path / "report.json"
    args = [
        "detector",
        "eval",
        str(tmp_path / "d"),
        "--dataset",
        str(small_dataset),
        "--split",
        f"again={small_dataset}",
    ]
    assert main([*args, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "again (cross-fitted)" in printed and "right_toe" in printed
    assert set(json.loads(out.read_text())) == {"test", "again", "again (cross-fitted)"}
    assert main(["detector", "eval", str(tmp_path / "d"), "--dataset", str(small_dataset), "--split", "nameless"]) == 2
    assert "expected NAME=DATASET" in capsys.readouterr().err


def test_video_writes_every_frame_of_the_episode(tmp_path, capsys):
    torch.manual_seed(0)
    weights.save(KeypointDetector(DetectorConfig(keypoints=2)), tmp_path / "d")
    out = tmp_path / "episode.mp4"
    args = ["detector", "video", str(tmp_path / "d"), "--task", "cheetah-pixels", "--out", str(out), "--steps", "4"]
    assert main(args) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    assert int(cv2.VideoCapture(str(out)).get(cv2.CAP_PROP_FRAME_COUNT)) == 5


def test_bench_detector(monkeypatch, tmp_path, capsys):
    rows = [bench.Row("inference", "lean, batch 1", 1000.0, "frames/s")]
    monkeypatch.setattr(bench, "run", lambda domains, seconds, envs: rows)
    out = tmp_path / "bench.json"
    assert main(["bench", "detector", "--seconds", "0.1", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert "lean, batch 1" in captured.out and f"wrote {out}" in captured.out
    assert json.loads(out.read_text())["rows"][0]["value"] == 1000.0
    assert captured.err == ""
