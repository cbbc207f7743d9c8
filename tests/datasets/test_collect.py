import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import kpbench
from kpbench import datasets
from kpbench.cli import main
from kpbench.datasets import schema
from kpbench.fileio import file_sha256

from conftest import SMALL


def test_keypoints_in_the_file_match_the_env(small_dataset):
    """Each stored frame, restored into a fresh env from its state and texture, has the stored
    keypoints and frame; and a stored random-action episode replays step by step."""
    frames = datasets.load(small_dataset, split="all", kind="numpy")
    env = kpbench.make(frames.info()["task_id"])
    env.reset(seed=0)
    with schema.open_checked(small_dataset) as file:
        textures = [t.decode() for t in file["texture"][()]]
    for i in range(0, len(frames), 7):
        item = frames[i]
        frame = env.restore(np.concatenate([item["qpos"], item["qvel"]]), textures[i])
        np.testing.assert_array_equal(env.keypoint_info()["keypoints_2d"], item["keypoints_2d"])
        np.testing.assert_array_equal(frame, item["frame"])
    # The first episode comes from random actions: replay its actions from its first state.
    first = frames.batch(np.flatnonzero(frames._columns["episode"] == 0))
    env.restore(np.concatenate([first["qpos"][0], first["qvel"][0]]), textures[0])
    for step in range(1, 10):
        _, reward, _, _, info = env.step(first["actions"][step - 1])
        np.testing.assert_allclose(info["keypoints_2d"], first["keypoints_2d"][step], atol=0.05)
        assert reward == pytest.approx(first["rewards"][step], abs=1e-3)
    env.close()


def test_same_seed_same_file(small_dataset, tmp_path):
    again = datasets.collect(SMALL, tmp_path / "again.h5", progress=False)
    assert file_sha256(again) == file_sha256(small_dataset)  # same machine, same GL
    other = datasets.collect(
        datasets.Plan(SMALL.task_id, 60, SMALL.sources, seed=4, episode_steps=40), tmp_path / "other.h5", progress=False
    )
    with schema.open_checked(other) as a, schema.open_checked(small_dataset) as b:
        assert not np.array_equal(a["qpos"][:10], b["qpos"][:10])


def test_pose_source_spans_the_joint_limits(small_dataset):
    frames = datasets.load(small_dataset, split="all", kind="numpy")
    pose = frames.batch(np.flatnonzero(frames._columns["step"] >= 0))
    with schema.open_checked(small_dataset) as file:
        source = file["source"][()]
    angles = pose["qpos"][source == 1][:, 3:]
    env = kpbench.make("walker-joints")
    low, high = env.physics.model.jnt_range[3:].T
    assert (angles >= low - 1e-9).all() and (angles <= high + 1e-9).all()
    assert (angles.max(0) - angles.min(0) > 0.5 * (high - low)).all()  # diverse, not near one pose
    assert (pose["qvel"][source == 1] == 0).all()


def test_bad_plans_are_refused_before_any_work():
    with pytest.raises(ValueError, match="unknown source"):
        datasets.Plan("walker-joints", 10, ("teleport",), seed=0)
    with pytest.raises(ValueError, match="onnx"):
        datasets.Plan("walker-joints", 10, ("policy:model.pt",), seed=0)
    with pytest.raises(kpbench.errors.UnknownTaskError):
        datasets.Plan("walker-jump", 10, ("random",), seed=0)
    with pytest.raises(ValueError, match="the noise after @ must be a number >= 0"):
        datasets.Plan("walker-joints", 10, ("policy:model.onnx@loud",), seed=0)


def _descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (children, grandchildren...), read from /proc."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(parent, []).append(int(stat.parent.name))
    found, pending = [], [pid]
    while pending:
        for child in children.get(pending.pop(), []):
            found.append(child)
            pending.append(child)
    return found


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has ended
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")
def test_sigkill_ends_the_workers_and_a_later_collection_to_another_path_cleans_up(tmp_path):
    """The workers outlived a SIGKILLed collection by 15-20 s, writing shards (their parent, the
    forkserver, outlives the caller while they run), and only a collection to the same path
    removed what they left."""
    out = tmp_path / "killed.h5"
    command = [sys.executable, "-m", "kpbench.cli", "data", "collect", "cheetah-joints", "--source", "random"]
    process = subprocess.Popen(
        [*command, "--frames", "20000", "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.time() + 60
    while not any(p.name.endswith(".shard0.tmp.h5") for p in tmp_path.iterdir()) and time.time() < deadline:
        time.sleep(0.2)
    time.sleep(1.0)
    started = _descendants(process.pid)  # the workers, the forkserver, the resource tracker
    assert len(started) >= 3
    process.send_signal(signal.SIGKILL)
    process.wait()
    deadline = time.time() + 5
    while any(_running(pid) for pid in started) and time.time() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in started if _running(pid)]
    assert not out.exists()
    leftovers = [p for p in tmp_path.iterdir() if p.name.startswith(".killed.h5.")]
    assert leftovers  # only temporaries, named after the final file and the dead writer's pid
    other = tmp_path / "other.h5"
    result = subprocess.run(
        [*command, "--frames", "200", "--out", str(other)], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("left by a kpbench process that was killed") == len(leftovers)
    assert datasets.verify(other)["frames"] == 200
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.h5"]


def _linear_onnx_policy(path, obs_dim=17, act_dim=6):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(0)
    weights = numpy_helper.from_array(rng.normal(0, 0.3, (obs_dim, act_dim)).astype(np.float32), "W")
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["obs", "W"], ["h"]), helper.make_node("Tanh", ["h"], ["actions"])],
        "policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, [1, obs_dim])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, [1, act_dim])],
        initializer=[weights],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, path)
    return weights


def test_policy_source_drives_the_robot_with_noise(tmp_path):
    policy = tmp_path / "policy.onnx"
    _linear_onnx_policy(policy)
    plan = datasets.Plan("walker-joints", 40, (f"policy:{policy}",), seed=0, episode_steps=20, shards=1, noise=0.0)
    path = datasets.collect(plan, tmp_path / "policy.h5", progress=False)
    frames = datasets.load(path, split="all", kind="numpy")
    batch = frames.batch(np.arange(len(frames)))
    acting = batch["step"] < 19  # the last frame of an episode applies no action
    assert (np.abs(batch["actions"][acting]) > 0).any() and (np.abs(batch["actions"]) <= 1).all()
    env = kpbench.make("walker-joints")  # with noise 0 the stored actions are the policy's own
    import onnxruntime

    session = onnxruntime.InferenceSession(str(policy), providers=["CPUExecutionProvider"])
    env.reset(seed=0)
    env.restore(np.concatenate([batch["qpos"][0], batch["qvel"][0]]))
    observation = env.robot.state()[env.robot.joint_state_index].astype(np.float32)  # joints
    expected = session.run(None, {"obs": observation[None]})[0][0]
    np.testing.assert_allclose(batch["actions"][0], expected, atol=1e-5)
    assert frames.info()["sources"] == [f"policy:{policy}"]


def test_a_policy_source_may_carry_its_own_noise(tmp_path):
    policy = tmp_path / "policy.onnx"
    _linear_onnx_policy(policy)
    sources = (f"policy:{policy}@0", f"policy:{policy}@0.5")
    plan = datasets.Plan("walker-joints", 40, sources, seed=0, episode_steps=20, shards=1, noise=0.3)
    batch = (frames := datasets.load(datasets.collect(plan, tmp_path / "p.h5", progress=False), "all", "numpy")).batch(
        np.arange(40)
    )
    env = kpbench.make("walker-joints")
    import onnxruntime

    session = onnxruntime.InferenceSession(str(policy), providers=["CPUExecutionProvider"])
    gaps = []
    for source in (0, 1):  # the first frame of each source's episode: the policy's action plus its noise
        row = int(np.flatnonzero(batch["source"] == source)[0])
        env.restore(np.concatenate([batch["qpos"][row], batch["qvel"][row]]))
        observation = env.robot.state()[env.robot.joint_state_index].astype(np.float32)  # joints
        gaps.append(np.abs(batch["actions"][row] - session.run(None, {"obs": observation[None]})[0][0]).max())
    assert gaps[0] < 1e-5 < 0.05 < gaps[1] and frames.info()["sources"] == list(sources)


def test_full_pitch_poses_turn_the_robot_upside_down_too(tmp_path):
    plan = datasets.Plan("cheetah-joints", 60, ("pose:full-pitch",), seed=0, episode_steps=20, shards=1)
    batch = datasets.load(datasets.collect(plan, tmp_path / "p.h5", progress=False), "all", "numpy").batch(
        np.arange(60)
    )
    pitch = batch["qpos"][:, 2]  # cheetah's rooty; plain "pose" keeps it within +-0.5 rad
    assert pitch.min() < -2.5 and pitch.max() > 2.5 and (np.abs(pitch) <= np.pi + 1e-9).all()


def test_a_collection_takes_its_sizes_from_the_task(small_dataset, make_env):
    env = make_env(SMALL.task_id)
    render, model = kpbench.registry.spec(SMALL.task_id).render, env.physics.model
    with schema.open_checked(small_dataset) as file:
        dims = schema.file_dims(file, small_dataset)
    assert dims == schema.Dims(
        render.height, render.width, env.robot.num_keypoints, model.nq, model.nv, env.action_space.shape[0]
    )


def test_a_file_size_limit_during_collection_is_one_line_and_leaves_nothing(tmp_path):
    """A full disk or ``ulimit -f`` ended in h5py's RuntimeError traceback, from a worker."""
    out = tmp_path / "out" / "limited.h5"
    command = (
        f"ulimit -f 40 && exec {sys.executable} -m kpbench.cli data collect walker-joints --frames 30 "
        f"--source random --episode-steps 15 --shards 1 --processes 1 --out {out}"
    )
    result = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=300)
    last = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr[-3000:]
    assert last.startswith(f"kpbench data: error: {out}: the file size limit of this process (41.0 kB, `ulimit -f`)"), (
        last
    )
    assert "it needs about" in last and "raise the limit" in last
    assert list(out.parent.iterdir()) == []


def _episode_lengths(path) -> list[int]:
    with schema.open_checked(path) as file:
        episodes = file["episode"][()]
    return np.bincount(episodes).tolist()


def test_episodes_n_makes_n_whole_episodes_over_any_shards(tmp_path, capsys):
    """``--frames 5005 --episode-steps 1001`` with 2 shards gave 6 uneven episodes, not 5; the
    same case, scaled down: 55 frames of 11-frame episodes over 2 shards."""
    uneven = datasets.Plan("walker-joints", 55, ("random",), seed=0, episode_steps=11, shards=2)
    assert sorted(n for job in uneven.shard_jobs() for _, n in job) == [27, 28]  # 6 episodes: 11, 11, 5, 11, 11, 6
    out = tmp_path / "five.h5"
    args = ["data", "collect", "walker-joints", "--source", "random", "--episodes", "5", "--episode-steps", "11"]
    assert main([*args, "--out", str(out)]) == 0
    assert _episode_lengths(out) == [11] * 5
    with schema.open_checked(out) as file:
        command = schema.read_attributes(file)["command"]
    assert "--episodes 5 " in command and "--frames" not in command
    assert "(55 frames" in capsys.readouterr().out


def test_whole_episodes_by_default_and_no_empty_shards():
    plan = datasets.Plan.of_episodes("walker-joints", 1, ("random", "random"), seed=0, shards=4)
    assert plan.episode_steps == kpbench.spec("walker-joints").episode_steps + 1 and plan.frames == 1001
    assert plan.shard_jobs() == [[(0, 1001)]]
    with pytest.raises(ValueError, match="--episodes must be a positive integer"):
        datasets.Plan.of_episodes("walker-joints", 0, ("random",), seed=0)
    with pytest.raises(ValueError, match="not 30"):
        datasets.Plan("walker-joints", 30, ("random",), seed=0, episode_steps=11, episodes=2)
    with pytest.raises(SystemExit):  # --frames and --episodes together
        main(["data", "collect", "walker-joints", "--source", "random", "--episodes", "2", "--frames", "9"])
