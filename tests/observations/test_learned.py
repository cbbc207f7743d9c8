"""The learned-kp observation: shipped weights pinned by the task version, a user's own detector,
batched detection in vector envs."""

import shutil

import numpy as np
import pytest
import torch

import kpbench
from kpbench import registry
from kpbench.observations import weights
from kpbench.observations.network import DetectorConfig, KeypointDetector

from conftest import random_actions

CURRENT = ["cheetah-black-v3", "cheetah-textured-v2", "walker-black-v3", "walker-textured-v2"]


def _shipped(task_id: str):
    return weights.shipped(kpbench.spec(task_id).weights_sha256)


@pytest.fixture(scope="module")
def own_detector(tmp_path_factory):
    torch.manual_seed(5)
    folder = tmp_path_factory.mktemp("detector")
    weights.save(KeypointDetector(DetectorConfig(keypoints=10)), folder)
    return folder


@pytest.mark.parametrize("name", CURRENT)
def test_shipped_weights_are_the_ones_the_current_version_pins(name):
    folder = weights.SHIPPED / name
    domain, family, version = name.split("-")
    (pin,) = [p for p in registry.WEIGHTS if (p.domain, p.family, f"v{p.version}") == (domain, family, version)]
    assert weights.weights_sha256(folder) == pin.sha256 and weights.shipped(pin.sha256) == folder
    assert (folder / weights.WEIGHTS).stat().st_size <= 2_000_000
    _, card = weights.load(folder)
    assert card["sha256"] == pin.sha256
    assert card["dataset"]["sha256"] and card["training"]["command"].startswith("kpbench detector train")
    assert set(card["quality"]["error_pct_of_width"]) == {"detector", "mean_pose", "random_init", "pca20"}


def test_the_manifest_addresses_every_shipped_file_by_its_content():
    manifest = weights.manifest()
    folders = {f.name for f in weights.SHIPPED.iterdir() if f.is_dir()}
    assert set(manifest.values()) == folders and len(manifest) == len(folders)
    for sha256, folder in manifest.items():
        assert weights.weights_sha256(weights.SHIPPED / folder) == sha256, folder
    assert {pin.sha256 for pin in registry.WEIGHTS} == set(manifest)  # every file is pinned, every pin shipped


def test_every_learned_kp_spec_pins_the_weights_of_its_background_s_family():
    from kpbench.backgrounds import BACKGROUNDS

    for task_id in kpbench.list_tasks():
        task = kpbench.spec(task_id)
        if task.observation == "learned-kp":
            family = BACKGROUNDS[task.background].detector_family
            assert _shipped(task_id).name == f"{task.domain}-{family}-v{task.version}", task_id
        else:
            assert task.weights_sha256 is None


def test_every_task_version_finds_the_weights_it_pins():
    for task_id in kpbench.list_tasks(all_versions=True):
        task = kpbench.spec(task_id)
        if task.observation == "learned-kp":
            assert weights.weights_sha256(_shipped(task_id)) == task.weights_sha256, task_id
    assert _shipped("walker-learned-kp-v0").name == "walker-black-v0"
    assert _shipped("walker-learned-kp-v1").name == "walker-black-v1"
    with pytest.raises(weights.WeightsError, match="no shipped detector weights have sha256 000000000000"):
        weights.shipped("0" * 64)


def test_an_old_version_still_observes_with_its_own_weights(make_env):
    observation, _ = make_env("walker-learned-kp-v0").reset(seed=2)
    newest, _ = make_env("walker-learned-kp").reset(seed=2)
    assert observation.shape == newest.shape == (29,)
    np.testing.assert_allclose(observation[20:], newest[20:], rtol=1e-6)  # same state, same velocities
    assert not np.allclose(observation[:20], newest[:20], atol=1e-3)  # other weights, other keypoints


def test_observation_is_the_detectors_keypoints_then_joint_velocities(make_env):
    env = make_env("walker-learned-kp")
    joints = make_env("walker-joints")
    observation, _ = env.reset(seed=4)
    joint_observation, _ = joints.reset(seed=4)
    assert observation.shape == (29,) and env.observation_space.contains(observation)
    detector, _ = weights.load(_shipped("walker-learned-kp"))
    with torch.no_grad():
        keypoints, _ = detector(torch.from_numpy(env.render()[None]))
    np.testing.assert_allclose(observation[:20], keypoints.numpy().ravel(), atol=1e-6)
    np.testing.assert_allclose(observation[20:], joint_observation[8:], rtol=1e-6)
    pixels = env.observed_keypoints_2d(observation)
    assert pixels.shape == (10, 2) and ((pixels >= 0) & (pixels <= 127)).all()
    assert joints.observed_keypoints_2d(joint_observation) is None


def test_own_weights_change_the_spec_and_the_observation(make_env, own_detector):
    env = make_env("cheetah-learned-kp", weights=str(own_detector))
    shipped_sha = kpbench.spec("cheetah-learned-kp").weights_sha256
    assert env.task_spec.weights_sha256 == weights.weights_sha256(own_detector) != shipped_sha
    assert env.task_spec.id == "cheetah-learned-kp-v3"
    shipped = make_env("cheetah-learned-kp")
    a, _ = env.reset(seed=0)
    b, _ = shipped.reset(seed=0)
    assert not np.allclose(a[:20], b[:20]) and np.allclose(a[20:], b[20:])


def test_the_never_released_detector_argument_is_refused_by_name(own_detector):
    with pytest.raises(kpbench.errors.UnknownArgumentError, match=r"unknown keyword argument\(s\) \['detector'\]"):
        kpbench.make("cheetah-learned-kp", detector=str(own_detector))
    assert not hasattr(kpbench.spec("cheetah-learned-kp"), "detector")  # the spec's never-released name


def test_weights_for_a_task_without_a_detector_are_refused(own_detector):
    with pytest.raises(ValueError, match="only tasks whose observation comes from a detector"):
        kpbench.make("walker-joints", weights=str(own_detector))


def test_weights_for_other_frames_are_refused(tmp_path):
    weights.save(KeypointDetector(DetectorConfig(keypoints=10, frame_size=64)), tmp_path)
    with pytest.raises(weights.WeightsError, match=r"reads \(64, 64, 3\) frames, cheetah-learned-kp-v3 renders"):
        kpbench.make("cheetah-learned-kp", weights=str(tmp_path))


def test_weights_that_differ_from_the_pin_are_refused(monkeypatch, tmp_path):
    shutil.copytree(_shipped("walker-learned-kp"), tmp_path / "walker-black-v3")
    shutil.copy(weights.MANIFEST, tmp_path / weights.MANIFEST.name)
    path = tmp_path / "walker-black-v3" / weights.WEIGHTS
    data = bytearray(path.read_bytes())
    data[-1] ^= 1  # one flipped bit in the last weight
    path.write_bytes(bytes(data))
    monkeypatch.setattr(weights, "SHIPPED", tmp_path)
    monkeypatch.setattr(weights, "MANIFEST", tmp_path / weights.MANIFEST.name)
    with pytest.raises(weights.WeightsError, match=r"are not the .* that walker-learned-kp-v3 pins"):
        kpbench.make("walker-learned-kp")
    with pytest.raises(kpbench.errors.KpbenchError, match="no detector weights"):
        kpbench.make("walker-learned-kp", weights=str(tmp_path / "nowhere"))


@pytest.mark.parametrize(
    "scale, message",
    [(float("nan"), "NaN or infinite values in"), (1e30, "NaN or infinite keypoints on a black frame")],
    ids=["nan", "overflowing"],
)
def test_weights_that_give_non_finite_keypoints_are_refused(tmp_path, scale, message):
    detector = KeypointDetector(DetectorConfig(keypoints=10))
    with torch.no_grad():
        for parameter in detector.parameters():
            parameter.mul_(scale)
    weights.save(detector, tmp_path)
    with pytest.raises(weights.WeightsError, match=message):
        kpbench.make("cheetah-learned-kp", weights=str(tmp_path))


def test_own_weights_that_are_not_what_their_card_records_are_refused(tmp_path, own_detector):
    shutil.copytree(own_detector, tmp_path / "copy")
    path = tmp_path / "copy" / weights.WEIGHTS
    data = bytearray(path.read_bytes())
    data[-1] ^= 1
    path.write_bytes(bytes(data))
    with pytest.raises(weights.WeightsError, match=r"is not the \w{12} that its detector.json records"):
        kpbench.make("cheetah-learned-kp", weights=str(tmp_path / "copy"))


def test_async_vector_env_batches_detection_and_matches_single_envs(make_env):
    envs = kpbench.make_vec("cheetah-learned-kp", 4, "async")
    try:
        observations, _ = envs.reset(seed=10)
        actions = random_actions(5, seed=2)
        for action in actions:
            observations, *_ = envs.step(np.tile(action, (4, 1)))
    finally:
        envs.close()
    for i in range(4):
        env = make_env("cheetah-learned-kp")
        observation, _ = env.reset(seed=10 + i)
        for action in actions:
            observation, *_ = env.step(action)
        np.testing.assert_allclose(observations[i], observation, atol=1e-5)


def test_include_confidence_appends_the_k_confidences(make_env):
    env = make_env("cheetah-learned-kp", include_confidence=True)
    plain = make_env("cheetah-learned-kp")
    assert env.task_spec.include_confidence and not plain.task_spec.include_confidence
    observation, _ = env.reset(seed=3)
    plain_observation, _ = plain.reset(seed=3)
    assert observation.shape == (39,) and env.observation_space.contains(observation)
    np.testing.assert_allclose(observation[:29], plain_observation, atol=1e-6)
    detector, _ = weights.load(_shipped("cheetah-learned-kp"))
    with torch.no_grad():
        _, confidence = detector(torch.from_numpy(env.render()[None]))
    np.testing.assert_allclose(observation[29:], confidence.numpy().ravel(), atol=1e-6)
    with pytest.raises(ValueError, match="take include_confidence"):
        kpbench.make("cheetah-pixels", include_confidence=True)


def test_onnx_inference_equals_the_torch_detector_on_batches():
    from kpbench.observations.onnx_detector import OnnxDetector

    detector, _ = weights.load(_shipped("walker-learned-kp"))
    frames = np.random.default_rng(0).integers(0, 256, (5, 128, 128, 3), dtype=np.uint8)
    keypoints, confidence = OnnxDetector(detector)(frames)
    with torch.no_grad():
        expected = detector(torch.from_numpy(frames))
    np.testing.assert_allclose(keypoints, expected[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(confidence, expected[1].numpy(), atol=1e-5)
    with pytest.raises(ValueError, match="expected uint8 frames"):
        OnnxDetector(detector)(frames.astype(np.float32))


# Measured on the shipped textured detectors (v2), mean keypoint displacement: the same pose drawn
# on three training textures, cheetah 0.34 px and walker 2.58 px; three different poses on one
# texture, 3.77 and 15.24 px. The placeholder v0 weights: 31.4 and 9.8 px for the same pose, more
# than for another pose (16.0, 4.9): they followed the background.
SAME_STATE_TOLERANCE_PX = {"cheetah": 1.0, "walker": 4.0}
SAME_OVER_OTHER = 1 / 3


@pytest.mark.parametrize("domain", ["cheetah", "walker"])
def test_textured_keypoints_follow_the_robot_not_the_background(domain, make_env, tmp_path):
    from kpbench import datasets
    from kpbench.camera import normalized_to_pixels
    from kpbench.detector import evaluate

    detector, _ = weights.load(_shipped(f"{domain}-learned-kp-textured"))
    plan = datasets.Plan(f"{domain}-joints", 3, ("pose",), seed=11, episode_steps=2, shards=1)
    poses = datasets.load(datasets.collect(plan, tmp_path / "poses.h5", progress=False), "all", "numpy").batch(
        np.arange(3)
    )
    states = np.concatenate([poses["qpos"], poses["qvel"]], axis=1)
    env = make_env(f"{domain}-pixels-textured")
    env.reset(seed=0)
    textures = (0, 57, 99)
    frames = [env.restore(state, f"train-{t:03d}").copy() for state in states for t in textures]
    learned = evaluate.detect(detector, np.stack(frames))[0]
    keypoints = normalized_to_pixels(learned, 128).reshape(len(states), len(textures), -1, 2)

    def distance(a, b):
        return np.linalg.norm(a - b, axis=-1).mean()

    same = np.mean([distance(k[0], k[i]) for k in keypoints for i in range(1, len(textures))])
    other = np.mean([distance(keypoints[i, 0], keypoints[j, 0]) for i in range(3) for j in range(i + 1, 3)])
    assert same < SAME_STATE_TOLERANCE_PX[domain] and same < SAME_OVER_OTHER * other, (same, other)
