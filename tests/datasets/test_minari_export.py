"""``kpbench data export --minari``, read back by the real minari package."""

import os
import subprocess
import sys

import numpy as np
import pytest

from kpbench import datasets
from kpbench.cli import main
from kpbench.datasets import minari_export
from kpbench.errors import InvalidArgumentError, WriteError
from tests.test_fileio import file_size_limit

minari = pytest.importorskip("minari")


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
            ["data", "export", str(action_dataset), "--minari", "kpbench/two-v0", "--observations", "joints", "pixels"]
        )
        == 0
    )
    assert "wrote Minari dataset kpbench/two-v0 (4 episodes)" in capsys.readouterr().out
    dataset = minari.load_dataset("kpbench/two-v0")
    assert sorted(dataset.observation_space.spaces) == ["joints", "pixels"]
    assert main(["data", "export", str(action_dataset), "--minari", "kpbench/two-v0"]) != 0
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
