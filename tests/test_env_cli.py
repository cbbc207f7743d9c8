import json
from pathlib import Path

import cv2
import numpy as np

import kpbench
import kpbench.env
from kpbench import bench, cli, env_cli, media, registry, rollout

POLICIES = Path(__file__).parents[1] / "baselines" / "policies"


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


def _root_x(env, observation, info):
    return float(env.physics.named.data.qpos["rootx"][0])


def test_render_with_the_reference_policy_walks_where_random_actions_fall():
    # the shipped joints policy drives a true-kp video: the joints twin is stepped alongside
    policy, acts_on = env_cli._render_policy("reference", "walker-true-kp")
    assert acts_on == "walker-joints-v0"
    walked = rollout.policy_rollout("walker-true-kp", lambda o: policy(o)[0], 150, picture=_root_x, acts_on=acts_on)
    fell = rollout.random_rollout("walker-true-kp", 150, picture=_root_x)
    assert walked.frames[-1] - walked.frames[0] > 3.0  # metres forward in 5 s (5.0 measured)
    assert abs(fell.frames[-1] - fell.frames[0]) < 1.0  # a fallen robot slides (0.5 measured)


def test_render_policy_names_a_policy_of_another_robot_or_observation(tmp_path, capsys):
    png = tmp_path / "frame.png"
    cheetah = str(POLICIES / "cheetah-joints-v0-seed0.onnx")
    assert cli.main(["render", "walker-joints", "--policy", cheetah, "--out", str(png)]) == 2
    assert "trained on cheetah-joints-v0, another robot" in capsys.readouterr().err
    pixels = str(POLICIES / "walker-pixels-v0-seed0.onnx")
    assert cli.main(["render", "walker-true-kp", "--policy", pixels, "--out", str(png)]) == 2
    assert "render walker-pixels-v0" in capsys.readouterr().err
    assert cli.main(["render", "walker-learned-kp", "--policy", "reference", "--steps", "3", "--out", str(png)]) == 0
    assert "walker-learned-kp-v3, policy reference" in capsys.readouterr().out
    assert cv2.imread(str(png)).shape == (512, 512, 3)


def test_bench_writes_a_table_and_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    options = ["--seconds", "0.2", "--domains", "cheetah", "--observations", "pixels", "--backgrounds", "black"]
    assert cli.main(["bench", "env", *options, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "dm_control + physics.render" in printed and "async x2" in printed
    rows = json.loads(out.read_text())["rows"]
    assert {(r["config"], r["mode"]) for r in rows} == {
        ("dm_control", "single"),
        ("dm_control + physics.render", "single"),
        ("pixels-black", "single"),
        ("pixels-black", "async x2"),
    }
    assert all(r["steps_per_s"] > 0 for r in rows)


def test_list_reads_each_shape_through_one_call(monkeypatch, capsys):
    seen = []

    def shape(task):
        seen.append(task.id)
        return (7,)

    monkeypatch.setattr(registry, "observation_shape", shape)
    assert cli.main(["list", "--all-versions"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(seen) == len(kpbench.list_tasks(all_versions=True)) == len(lines) - 1
    assert all(line.endswith("(7,)") for line in lines[1:])


def test_list_builds_no_env(monkeypatch, capsys):
    def refuse(*args, **kwargs):
        raise AssertionError("kpbench list built an env")

    monkeypatch.setattr(kpbench.env.KeypointEnv, "__init__", refuse)
    assert cli.main(["list"]) == 0
    assert "walker-learned-kp-v3" in capsys.readouterr().out


def test_bench_targets_prints_the_ratios_and_writes_json(tmp_path, capsys):
    out = tmp_path / "targets.json"
    args = ["bench", "env", "--targets", "--domains", "cheetah", "--loads", "idle", "--seconds", "0.1"]
    assert cli.main([*args, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "dm_control Environment.step" in printed and "mjr_readPixels" in printed
    rows = {r["loop"]: r for r in json.loads(out.read_text())["rows"]}
    assert list(rows) == [bench.DM_STEP, bench.RENDER_FLOOR, "joints", "true-kp", "pixels", "learned-kp"]
    assert rows["learned-kp"]["baseline"] == "pixels" and rows["pixels"]["target"] == 0.95
    assert all(r["steps_per_s"] > 0 and r["load_average"] >= 0 for r in rows.values())
    learned = rows["learned-kp"]
    assert learned["vs_baseline"] == learned["steps_per_s"] / rows["pixels"]["steps_per_s"]
