import subprocess
import sys

import h5py
import numpy as np
import pytest

from kpbench import datasets, software
from kpbench.datasets import DatasetError, schema


def test_layout_and_attributes(small_dataset):
    with schema.open_checked(small_dataset) as file:
        n = file.attrs["frames"]
        assert file["frames"].shape == (n, 128, 128, 3) and file["frames"].chunks == (1, 128, 128, 3)
        assert file["frames"].compression == "gzip"
        assert file["keypoints_2d"].shape == (n, 8, 2) and file["keypoints_3d"].shape == (n, 8, 3)
        assert file["camera_matrix"].shape == (n, 3, 4)
        info = schema.read_attributes(file)
    assert set(schema.ATTRIBUTES) <= set(info)
    assert info["schema_version"] == schema.SCHEMA_VERSION and info["task_id"] == "walker-joints-textured-v0"
    assert info["background"] == "textured" and info["render_settings"]["camera"] == "side"
    assert len(info["keypoint_names"]) == 8 and info["sources"] == ["random", "pose"]
    assert info["software"] == software.versions()
    assert datasets.publish(small_dataset)["attributes"]["software"] == software.versions()  # the catalogue's card


def test_truncated_file_is_one_line(dataset_copy):
    data = dataset_copy.read_bytes()
    dataset_copy.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="not a complete HDF5 file") as caught:
        datasets.load(dataset_copy, kind="numpy")
    assert str(dataset_copy) in str(caught.value) and "\n" not in str(caught.value)


def test_wrong_schema_version(dataset_copy):
    with h5py.File(dataset_copy, "a") as file:
        file.attrs["schema_version"] = 99
    with pytest.raises(DatasetError, match="schema version 99, but this kpbench reads version 1"):
        datasets.load(dataset_copy, kind="numpy")


def test_corrupted_state_is_caught_by_verify(dataset_copy):
    with h5py.File(dataset_copy, "a") as file:
        file["qpos"][3, 2] += 0.5
    with pytest.raises(DatasetError, match="state digest mismatch"):
        datasets.verify(dataset_copy)


def test_corrupted_frame_is_caught_on_read(dataset_copy):
    with h5py.File(dataset_copy, "r") as file:
        offset = file["frames"].id.get_chunk_info(5).byte_offset
    with open(dataset_copy, "r+b") as handle:
        handle.seek(offset + 40)
        handle.write(b"\xff" * 64)
    frames = datasets.load(dataset_copy, split="all", kind="numpy")
    with pytest.raises(DatasetError, match="frame 5 is corrupted"):
        frames[5]


def test_not_a_kpbench_file(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as file:
        file["x"] = np.zeros(3)
    with pytest.raises(DatasetError, match="not a kpbench dataset"):
        datasets.load(path, kind="numpy")


def test_cli_errors_are_one_line_and_exit_2(dataset_copy):
    dataset_copy.write_bytes(dataset_copy.read_bytes()[:1000])
    result = subprocess.run(
        [sys.executable, "-m", "kpbench.cli", "data", "verify", str(dataset_copy)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "not a complete HDF5 file" in result.stderr and "Traceback" not in result.stderr
