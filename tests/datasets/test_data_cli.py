import json

import pytest

from kpbench import cli, datasets
from kpbench.datasets import DatasetError

DATA_COMMANDS = ["collect", "list", "get", "verify", "export", "publish"]


@pytest.mark.parametrize("command", [[], *([c] for c in DATA_COMMANDS)])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["data", *command, "--help"])
    assert exit_info.value.code == 0 and "usage: kpbench data" in capsys.readouterr().out


def test_list_shows_the_catalogue_and_the_cache(capsys):
    assert cli.main(["data", "list"]) == 0
    out = capsys.readouterr().out
    for name in ("cheetah-black-10k-v0", "walker-black-10k-v0", "cheetah-textured-10k-v0", "walker-textured-10k-v0"):
        assert name in out
    assert " no " in out and "kpbench data collect walker-joints-v0 --frames 10000" in out
    expert = next(line for line in out.splitlines() if line.startswith("walker-black-offline-expert-50k-v0 "))
    assert " 816.3 " in expert and "--episode-steps 1001" in expert  # its mean return, at a glance


def test_collect_verify_publish_get(tmp_path, small_dataset, capsys):
    out = tmp_path / "cli.h5"
    assert (
        cli.main(
            [
                "data",
                "collect",
                "cheetah-joints",
                "--frames",
                "60",
                "--source",
                "random",
                "--episode-steps",
                "30",
                "--seed",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "wrote" in capsys.readouterr().out and datasets.verify(out)["frames"] == 60
    entry = datasets.publish(small_dataset, (small_dataset.as_uri(),))
    entry["name"] = "tiny-v0"
    catalogue_file = tmp_path / "catalogue.json"
    catalogue_file.write_text(json.dumps({"datasets": [entry]}))
    assert cli.main(["data", "get", "tiny-v0", "--catalogue", str(catalogue_file)]) == 0
    assert capsys.readouterr().out.strip().endswith("tiny-v0.h5")


def test_get_without_a_url_says_how_to_generate(capsys):
    assert cli.main(["data", "get", "walker-black-10k-v0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "kpbench data get walker-black-10k-v0 --generate" in err


def test_loading_a_dataset_not_in_the_cache_names_the_command_that_gets_it(monkeypatch):
    with pytest.raises(DatasetError, match=r"run `kpbench data get walker-black-10k-v0 --generate`$"):
        datasets.load("walker-black-10k-v0")  # no URL is published yet: only a local collection gets it
    monkeypatch.setenv("KPBENCH_DATA_URL", "https://mirror.example.org/kpbench")
    with pytest.raises(DatasetError, match=r"run `kpbench data get walker-black-10k-v0`$"):
        datasets.load("walker-black-10k-v0")


def test_bench_data(monkeypatch, tmp_path, capsys):
    from kpbench.datasets import bench

    monkeypatch.setattr(
        bench, "run", lambda frames: [("collection (2 shards, 2 processes)", float(frames), "frames/s")]
    )
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "data", "--frames", "123", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.out.splitlines() == [
        f"{'measure':52} {'value':>10}  unit",
        f"{'collection (2 shards, 2 processes)':52} {123.0:10.1f}  frames/s",
        f"wrote {out}",
    ]
    assert json.loads(out.read_text()) == [
        {"measure": "collection (2 shards, 2 processes)", "value": 123.0, "unit": "frames/s"}
    ]
    assert captured.err == ""
