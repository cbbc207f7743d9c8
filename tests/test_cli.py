import argparse
import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

import kpbench
from kpbench import cli, media


def _commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """Every (sub)command the parser has, so that a new one cannot miss its --help test."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield [*prefix, name]
                yield from _commands(sub, (*prefix, name))


COMMANDS = list(_commands(cli.build_parser()))


def kpbench_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "kpbench.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("command", [[], *COMMANDS], ids=lambda c: " ".join(c) or "kpbench")
def test_help_on_every_command(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main([*command, "--help"])
    assert exit_info.value.code == 0
    assert "usage: kpbench" in capsys.readouterr().out


def test_list_shows_every_task(capsys):
    assert cli.main(["list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 32
    shapes = {row["id"]: tuple(row["shape"]) for row in rows}
    assert shapes["walker-true-kp-v0"] == (33,) and shapes["cheetah-pixels-textured-v0"] == (128, 128, 3)
    assert shapes["walker-learned-kp-textured-heldout-v2"] == (29,)


def test_info_prints_the_versioned_spec(capsys):
    assert cli.main(["info", "cheetah-true-kp-textured"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["id"] == "cheetah-true-kp-textured-v0" and info["version"] == 0
    assert info["render"]["camera"] == "side" and len(info["keypoints"]) == 9


def test_render_overlays_the_detectors_keypoints_on_learned_kp_ids(tmp_path):
    png = tmp_path / "learned.png"
    assert cli.main(["render", "cheetah-learned-kp", "--out", str(png), "--steps", "3", "--overlay-keypoints"]) == 0
    env = kpbench.make("cheetah-learned-kp")
    env.action_space.seed(0)
    observation, info = env.reset(seed=0)
    for _ in range(3):
        observation, *_, info = env.step(env.action_space.sample())
    learned = media.overlay_keypoints(env.render(), env.observed_keypoints_2d(observation), 4)
    true = media.overlay_keypoints(env.render(), info["keypoints_2d"], 4)
    env.close()
    drawn = cv2.cvtColor(cv2.imread(str(png)), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(drawn, learned)
    assert not np.array_equal(drawn, true)


def test_render_png_and_mp4(tmp_path):
    png, mp4 = tmp_path / "frame.png", tmp_path / "episode.mp4"
    assert cli.main(["render", "walker-true-kp", "--out", str(png), "--steps", "5", "--overlay-keypoints"]) == 0
    assert cv2.imread(str(png)).shape == (512, 512, 3)
    assert cli.main(["render", "cheetah-pixels-textured", "--out", str(mp4), "--steps", "12", "--scale", "2"]) == 0
    video = cv2.VideoCapture(str(mp4))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 13 and int(video.get(cv2.CAP_PROP_FRAME_WIDTH)) == 256
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.mp4", "frame.png"]  # no temporary left


@pytest.mark.parametrize(
    "args, message",
    [
        (["info", "walker-jionts"], "did you mean 'walker-joints'"),
        (["render", "walker-joints", "--out", "x.gif"], "must end in .png"),
        (["render", "walker-joints", "--out", "x.png", "--steps", "-1"], "--steps must be >= 0"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message):
    result = kpbench_cli(*args)
    assert result.returncode == 2
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_bench_writes_a_table_and_json(tmp_path):
    out = tmp_path / "bench.json"
    result = kpbench_cli(
        "bench",
        "--seconds",
        "0.2",
        "--domains",
        "cheetah",
        "--observations",
        "pixels",
        "--backgrounds",
        "black",
        "--json",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    assert "dm_control + physics.render" in result.stdout and "async x2" in result.stdout
    rows = json.loads(out.read_text())["rows"]
    assert {(r["config"], r["mode"]) for r in rows} == {
        ("dm_control", "single"),
        ("dm_control + physics.render", "single"),
        ("pixels-black", "single"),
        ("pixels-black", "async x2"),
    }
    assert all(r["steps_per_s"] > 0 for r in rows)
