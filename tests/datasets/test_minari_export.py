"""``kpbench data export --minari``, read back by the real minari package."""

import os
import subprocess
import sys

import numpy as np
import pytest
from gymnasium import spaces

from kpbench import aligned, datasets
from kpbench.cli import main
from kpbench.datasets import cli as data_cli
from kpbench.datasets import minari_export
from kpbench.env import KeypointEnv
from kpbench.errors import InvalidArgumentError, WriteError
from tests.test_fileio import file_size_limit

minari = pytest.importorskip("minari")

# Two whole 1000-step episodes of random actions: the length of the catalogue's offline datasets,
# whose random and expert returns become the reference scores.
WHOLE = datasets.Plan("walker-joints", 2002, ("random",), seed=3, episode_steps=1001, shards=1)


@pytest.fixture(scope="module")
def whole_episodes(tmp_path_factory):
    return datasets.collect(WHOLE, tmp_path_factory.mktemp("whole") / "whole.h5", progress=False)


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def test_minari_reads_every_step_of_every_episode_unchanged(episodes, minari_root):
    path = minari_export.export(episodes, "kpbench/walker-test/actions-v0", progress=False)
    assert path == minari_root / "kpbench/walker-test/actions-v0"
    dataset = minari.load_dataset("kpbench/walker-test/actions-v0")
    assert dataset.total_episodes == len(episodes) and dataset.total_steps == sum(e.total_steps for e in episodes)
    for written, ours in zip(dataset.iterate_episodes(), episodes):
        for key, values in ours.observations.items():
            assert written.observations[key].dtype == values.dtype
            np.testing.assert_array_equal(written.observations[key], values, err_msg=key)
        np.testing.assert_array_equal(written.actions, ours.actions)
        np.testing.assert_array_equal(written.rewards, ours.rewards)
        np.testing.assert_array_equal(written.terminations, ours.terminations)
        np.testing.assert_array_equal(written.truncations, ours.truncations)
        np.testing.assert_array_equal(written.infos["keypoints_2d"], ours.infos["keypoints_2d"])
    env = dataset.recover_environment()
    try:
        assert env.unwrapped.task_ids == episodes.task_ids
        assert env.observation_space == dataset.observation_space
        observation, _ = env.reset(seed=0)
        assert dataset.observation_space.contains(observation)
    finally:
        env.close()


def test_minari_show_describes_it(episodes, minari_root):
    minari_export.export(episodes, "kpbench/shown-v0", progress=False)
    shown = subprocess.run(
        [os.path.join(os.path.dirname(sys.executable), "minari"), "show", "kpbench/shown-v0"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "COLUMNS": "200"},
    )
    assert shown.returncode == 0, shown.stderr
    assert "kpbench.aligned:AlignedEnv" in shown.stdout and "Total Episodes" in shown.stdout


def test_the_cli_exports_the_observations_asked_for(action_dataset, minari_root, capsys):
    assert (
        main(
            [
                *("data", "export", str(action_dataset), "--minari", "kpbench/two-v0", "--split", "all"),
                *("--observations", "joints", "pixels"),
            ]
        )
        == 0
    )
    assert "wrote Minari dataset kpbench/two-v0 (4 episodes)" in capsys.readouterr().out
    dataset = minari.load_dataset("kpbench/two-v0")
    assert sorted(dataset.observation_space.spaces) == ["joints", "pixels"]
    assert main(["data", "export", str(action_dataset), "--minari", "kpbench/two-v0", "--split", "all"]) != 0
    error = capsys.readouterr().err
    assert "exists" in error and len(error.strip().splitlines()) == 1


def test_a_failed_export_leaves_nothing(episodes, minari_root, monkeypatch):
    def broken(dataset, episodes):
        raise WriteError("checked and found wanting")

    monkeypatch.setattr(minari_export, "_check", broken)
    with pytest.raises(WriteError):
        minari_export.export(episodes, "kpbench/broken-v0", progress=False)
    assert not (minari_root / "kpbench" / "broken-v0").exists()
    assert [p.name for p in minari_root.iterdir() if p.name.startswith(".")] == []


def test_bad_ids_and_formats_are_named(episodes, minari_root):
    with pytest.raises(InvalidArgumentError, match="--data-format"):
        minari_export.export(episodes, "kpbench/fmt-v0", data_format="csv", progress=False)
    with pytest.raises(InvalidArgumentError, match="dataset id"):
        minari_export.export(episodes, "kpbench/bad id with spaces-vx/", progress=False)
    assert not any(minari_root.glob("**/data"))
    empty = datasets.load(episodes.path, split="test", kind="episodes", observations=["joints"])
    empty._bounds = []
    with pytest.raises(datasets.DatasetError, match="no episodes"):
        minari_export.export(empty, "kpbench/empty-v0", progress=False)


def test_a_file_size_limit_during_export_is_one_line_and_leaves_nothing(episodes, minari_root):
    """A full disk during ``export`` ended in h5py's raw RuntimeError traceback."""
    with pytest.raises(WriteError) as caught, file_size_limit(200_000):
        minari_export.export(episodes, "kpbench/walker-test/limited-v0", progress=False)
    message = str(caught.value)
    assert message.startswith(f"{minari_root / 'kpbench/walker-test/limited-v0'}: the file size limit") and (
        "it needs about" in message and "\n" not in message
    )
    assert not any(path.is_file() for path in minari_root.rglob("*")), list(minari_root.rglob("*"))


def test_reference_scores_come_from_the_catalogue_and_normalize(whole_episodes, minari_root):
    """``minari.get_normalized_score`` raised: the export recorded no reference scores."""
    episodes = datasets.load(whole_episodes, split="all", kind="episodes", observations=["joints"])
    minari_export.export(episodes, "kpbench/walker-black/random-v0", progress=False)
    dataset = minari.load_dataset("kpbench/walker-black/random-v0")
    random, expert = (
        datasets.catalogue.load()[f"walker-black-offline-{q}-50k-v0"].mean_return for q in ("random", "expert")
    )
    assert (dataset.storage.metadata["ref_min_score"], dataset.storage.metadata["ref_max_score"]) == (random, expert)
    np.testing.assert_allclose(minari.get_normalized_score(dataset, np.array([random, expert])), [0.0, 1.0])
    description = dataset.storage.metadata["description"]
    assert "walker-black-offline-random-50k-v0" in description and "walker-black-offline-expert-50k-v0" in description


def test_short_episodes_get_no_reference_scores_and_say_so(episodes, minari_root):
    """Scores of 1000-step episodes would mislead on 20-step ones."""
    assert minari_export.reference_scores(episodes) is None
    minari_export.export(episodes, "kpbench/short-v0", progress=False)
    metadata = minari.load_dataset("kpbench/short-v0").storage.metadata
    assert "ref_max_score" not in metadata and "No reference scores" in metadata["description"]


def test_one_observation_is_its_box_and_recovers_its_task_without_rendering(whole_episodes, minari_root):
    """A one-key export was a Dict (d3rlpy's get_minari refuses it), and the recovered env rendered."""
    episodes = datasets.load(whole_episodes, split="all", kind="episodes", observations=["joints"])
    minari_export.export(episodes, "kpbench/joints-v0", progress=False)
    dataset = minari.load_dataset("kpbench/joints-v0")
    assert isinstance(dataset.observation_space, spaces.Box)
    np.testing.assert_array_equal(dataset[1].observations, episodes[1].observations["joints"])
    env = dataset.recover_environment()
    try:
        assert isinstance(env.unwrapped, KeypointEnv) and env.unwrapped.task_spec.id == "walker-joints-v0"
        assert env.observation_space == dataset.observation_space
        env.reset(seed=0)
        for _ in range(5):
            observation, *_ = env.step(env.action_space.sample())
        assert dataset.observation_space.contains(observation)
        assert env.unwrapped._frame is None  # no frame was rendered: joints need none
    finally:
        env.close()


def test_a_dict_export_recovers_only_its_observations(episodes, minari_root):
    """joints and true_kp need no frame: the recovered aligned env renders none and has no detector."""
    two = datasets.load(episodes.path, split="all", kind="episodes", observations=["joints", "true_kp"])
    minari_export.export(two, "kpbench/two-keys-v0", progress=False)
    env = minari.load_dataset("kpbench/two-keys-v0").recover_environment()
    try:
        assert sorted(env.observation_space.spaces) == ["joints", "true_kp"]
        assert not any(provider.needs_frame for provider in env.unwrapped.providers.values())
        env.reset(seed=0)
        env.step(env.action_space.sample())
        assert env.unwrapped.base._frame is None
    finally:
        env.close()


def test_the_split_is_recorded_with_a_test_twin(whole_episodes, minari_root, capsys):
    """A Minari user trained on the held-out episodes without knowing: the export held them all."""
    args = ["data", "export", str(whole_episodes), "--minari", "kpbench/walker-black/split-v0"]
    assert main([*args, "--observations", "joints"]) == 0
    out = capsys.readouterr().out
    assert (
        "kpbench/walker-black/split-v0 (1 episodes)" in out and "kpbench/walker-black/split-test-v0 (1 episodes)" in out
    )
    file = datasets.load(whole_episodes, split="all", kind="episodes", observations=["joints"])
    expected = dict(file.episode_splits)
    for dataset_id, split in (
        ("kpbench/walker-black/split-v0", "train"),
        ("kpbench/walker-black/split-test-v0", "test"),
    ):
        dataset = minari.load_dataset(dataset_id)
        (metadata,) = dataset.storage.get_episode_metadata([0])
        assert metadata["split"] == split == expected[int(metadata["kpbench_episode"])]
        assert (
            dataset.storage.metadata["kpbench_split"] == split
            and f"the {split} split" in dataset.storage.metadata["description"]
        )
    assert main([*args, "--observations", "joints"]) != 0
    assert "exists" in capsys.readouterr().err


def test_a_failed_test_twin_removes_the_train_dataset(whole_episodes, minari_root, monkeypatch):
    real = minari_export.export

    def second_fails(episodes, dataset_id, *args, **kwargs):
        if dataset_id.endswith("-test-v0"):
            raise WriteError("the disk is gone")
        return real(episodes, dataset_id, *args, **kwargs)

    monkeypatch.setattr(minari_export, "export", second_fails)
    with pytest.raises(WriteError):
        minari_export.export_splits(whole_episodes, "kpbench/both-v0", ["joints"], progress=False)
    assert not (minari_root / "kpbench" / "both-v0").exists()


def test_no_remote_copy_is_claimed(episodes, minari_root):
    """``minari show`` prints `minari download ID` for every dataset; ours has no remote copy."""
    minari_export.export(episodes, "kpbench/local-v0", progress=False)
    description = minari.load_dataset("kpbench/local-v0").storage.metadata["description"]
    assert "no remote copy (`minari download` does not apply)" in description
    assert f"kpbench data get {episodes.path.stem} --generate" in description


def test_one_name_per_observation(episodes):
    """``datasets.load`` defaulted to "true-kp" where the episode keys said ``true_kp``."""
    assert episodes.observation_keys == list(aligned.OBSERVATIONS) == list(episodes[0].observations)
    assert aligned.OBSERVATIONS == data_cli.OBSERVATIONS == ("joints", "true_kp", "learned_kp", "pixels")
    assert aligned.member_ids("walker", observations=["true_kp"]) == aligned.member_ids(
        "walker", observations=["true-kp"]
    )
    with pytest.raises(InvalidArgumentError, match="true_kp"):
        aligned.member_ids("walker", observations=["truekp"])
