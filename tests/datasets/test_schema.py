import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from kpbench import cli, datasets, software
from kpbench.datasets import DatasetError, schema
from tests.datasets.conftest import write_synthetic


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


def test_cli_errors_are_one_line_and_exit_2(dataset_copy, capsys):
    dataset_copy.write_bytes(dataset_copy.read_bytes()[:1000])
    assert cli.main(["data", "verify", str(dataset_copy)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "not a complete HDF5 file" in err and "Traceback" not in err


def test_the_field_table_is_schema_version_1():
    """What every file of this version holds: a change here changes the files, so it must come
    with a new SCHEMA_VERSION."""
    fields = [(f.name, f.shape, f.dtype, f.item, f.state, f.deflate) for f in schema.FIELDS.values()]
    assert fields == [
        ("frames", ("height", "width", 3), "uint8", "frame", False, 1),
        ("keypoints_2d", ("keypoints", 2), "float32", "keypoints_2d", True, None),
        ("keypoints_3d", ("keypoints", 3), "float32", "keypoints_3d", True, None),
        ("camera_matrix", (3, 4), "float32", "camera_matrix", True, None),
        ("qpos", ("nq",), "float64", "qpos", True, None),
        ("qvel", ("nv",), "float64", "qvel", True, None),
        ("actions", ("actions",), "float32", "actions", True, None),
        ("rewards", (), "float32", "rewards", True, None),
        ("episode", (), "int32", "episode", True, None),
        ("step", (), "int32", "step", True, None),
        ("split", (), "uint8", None, True, None),
        ("source", (), "uint8", "source", True, None),
        ("texture", (), "S16", None, True, None),
    ]
    assert schema.STATE_FIELDS == tuple(name for name in schema.FIELDS if name != "frames")
    attributes = [(a.name, a.as_json, a.required) for a in schema.FILE_ATTRIBUTES.values()]
    assert attributes == [
        *((name, name in ("render_settings", "plan"), True) for name in schema.ATTRIBUTES),
        ("software", True, False),
    ]
    assert schema.ATTRIBUTES == (
        "schema_version",
        "kpbench_version",
        "task_id",
        "task_version",
        "domain",
        "background",
        "render_settings",
        "camera_intrinsic",
        "keypoint_names",
        "sources",
        "seed",
        "frames",
        "episodes",
        "test_episodes",
        "command",
        "plan",
        "state_sha256",
    )


def test_the_docs_schema_tables_are_the_field_table():
    docs = (Path(__file__).parents[2] / "docs" / "datasets.md").read_text()
    assert schema.describe() in docs


OTHER_SIZE = schema.Dims(height=48, width=64, keypoints=3, nq=5, nv=4, actions=2)


def test_create_makes_exactly_the_fields_of_the_table(tmp_path):
    with schema.create(tmp_path / "empty.h5", 7, OTHER_SIZE) as file:
        assert set(file) == set(schema.FIELDS)
        for name, field in schema.FIELDS.items():
            dataset = file[name]
            assert dataset.shape == (7, *field.row_shape(OTHER_SIZE)) and dataset.dtype == np.dtype(field.dtype)
            if field.deflate is None:
                assert dataset.chunks is None and dataset.compression is None
            else:
                assert dataset.chunks == (1, *dataset.shape[1:]) and dataset.compression == "gzip"
                assert dataset.compression_opts == field.deflate
        assert file["frames"].shape == (7, 48, 64, 3) and file["actions"].shape == (7, 2)
        assert schema.file_dims(file, "empty.h5") == OTHER_SIZE


def test_a_file_of_another_frame_size_reads_and_verifies(tmp_path):
    path = tmp_path / "other-size.h5"
    arrays = write_synthetic(path, OTHER_SIZE)
    assert datasets.verify(path)["frames"] == 6
    frames = datasets.load(path, split="all", kind="numpy")
    for i in range(len(frames)):
        item = frames[i]
        assert item["frame"].shape == (48, 64, 3)
        for name, field in schema.FIELDS.items():
            if field.item:
                np.testing.assert_array_equal(item[field.item], arrays[name][i])
    test = datasets.load(path, split="test", kind="numpy")
    np.testing.assert_array_equal(test.batch(np.arange(3))["frame"], arrays["frames"][3:])
    assert test.batch(np.array([], int))["frame"].shape == (0, 48, 64, 3)


def test_the_reader_yields_exactly_the_tables_item_fields(small_dataset):
    frames = datasets.load(small_dataset, split="all", kind="numpy")
    keys = {field.item for field in schema.FIELDS.values() if field.item}
    assert set(frames[0]) == keys and set(frames.batch(np.arange(2))) == keys
    for name, field in schema.FIELDS.items():
        if field.item:
            assert frames[0][field.item].dtype == np.dtype(field.dtype), name


def test_fields_of_disagreeing_sizes_or_other_dtypes_are_refused(tmp_path):
    path = tmp_path / "bad.h5"
    write_synthetic(path, OTHER_SIZE)
    with h5py.File(path, "a") as file:
        del file["keypoints_3d"]
        file["keypoints_3d"] = np.zeros((6, 4, 3), np.float32)  # K 4, where keypoints_2d says 3
    with pytest.raises(DatasetError, match=r"field keypoints_3d has rows of shape \(4, 3\), not \(N, K, 3\)"):
        datasets.verify(path)
    write_synthetic(path, OTHER_SIZE)
    with h5py.File(path, "a") as file:
        del file["qvel"]
        file["qvel"] = np.zeros((6, 4), np.float32)
    with pytest.raises(DatasetError, match=r"fields \['qvel'\] are not of the schema's dtypes"):
        datasets.load(path, kind="numpy")


def test_verify_inflates_every_frame_to_the_last(small_dataset, tmp_path, capsys, corrupt_frame):
    """A damaged frame fails ``kpbench data verify`` (it passed, as "a local build", when only
    reads checked the frames), naming the file and the first damaged frame."""
    copy = tmp_path / "small-v0.h5"
    shutil.copyfile(small_dataset, copy)
    entry = datasets.publish(small_dataset)
    entry["name"] = "small-v0"
    catalogue_file = tmp_path / "catalogue.json"
    catalogue_file.write_text(json.dumps({"datasets": [entry]}))
    last = entry["frames"] - 1
    corrupt_frame(copy, last)
    corrupt_frame(copy, last - 1)
    assert cli.main(["data", "verify", str(copy), "--catalogue", str(catalogue_file)]) == 2
    error = capsys.readouterr().err
    assert f"{copy}: frame {last - 1} is corrupted" in error and "and 1 more" in error
    assert len(error.strip().splitlines()) == 1


def _declaring(path: Path, frames: int) -> None:
    """A file with every field and attribute of the schema, declaring ``frames`` frames, holding none."""
    attributes = {name: "x" for name in schema.ATTRIBUTES}
    attributes.update({name: {} for name in schema.JSON_ATTRIBUTES})
    attributes.update(schema_version=schema.SCHEMA_VERSION, frames=frames, state_sha256="0" * 64)
    with schema.create(path, frames, OTHER_SIZE) as file:
        schema.write_attributes(file, attributes)


def test_a_small_file_declaring_huge_sizes_is_refused_before_any_allocation(tmp_path):
    """11 KB declaring 2x10^8 frames: verify allocated 11.9 GiB for it (here capped at 3 GiB of
    address space, where the old code failed with MemoryError)."""
    path = tmp_path / "huge.h5"
    _declaring(path, 200_000_000)
    assert path.stat().st_size < 20_000
    capped = (
        "import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30)); "
        "from kpbench import cli; sys.exit(cli.main(sys.argv[1:]))"
    )
    result = subprocess.run(
        [sys.executable, "-c", capped, "data", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr[-2000:]
    assert f"{path}: field frames declares 200000000 frames" in result.stderr and "does not hold" in result.stderr


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda f: (f.__delitem__("qpos"), f.create_group("qpos")), "field qpos is a group, not a dataset"),
        (lambda f: (f.__delitem__("qvel"), f.__setitem__("qvel", h5py.SoftLink("/qpos"))), "field qvel is a SoftLink"),
        (lambda f: f.attrs.__setitem__("schema_version", "one"), "attribute schema_version is 'one', not an integer"),
        (lambda f: f.attrs.__setitem__("frames", "six"), "attribute frames is 'six', not an integer"),
        (lambda f: f.attrs.__setitem__("plan", "{not json"), "attribute plan is not a JSON string"),
        (lambda f: f.attrs.__setitem__("state_sha256", np.arange(2)), "attribute state_sha256 is not a string"),
        (lambda f: (f.__delitem__("rewards"), f.create_dataset("rewards", (6,), "float32")), "field rewards declares"),
    ],
)
def test_a_malformed_file_is_one_dataset_error_that_names_it(tmp_path, damage, message):
    path = tmp_path / "malformed.h5"
    write_synthetic(path, OTHER_SIZE)
    with h5py.File(path, "a") as file:
        damage(file)
    for check in (lambda: datasets.verify(path), lambda: datasets.load(path, kind="numpy")):
        with pytest.raises(DatasetError, match=re.escape(message)) as caught:
            check()
        assert str(caught.value).startswith(f"{path}: ") and "\n" not in str(caught.value)


@pytest.mark.parametrize("flips", [40, pytest.param(300, marks=pytest.mark.slow)])
def test_a_flipped_byte_of_a_file_s_metadata_is_a_dataset_error_or_changes_nothing(tmp_path, flips):
    """h5py raised OSError, KeyError, RuntimeError or AttributeError from deep in its metadata,
    naming no file: each of ``flips`` flips outside the frames (spread evenly over them) now gives
    one DatasetError naming the file, or a file that still verifies and reads the same."""
    original = tmp_path / "original.h5"
    arrays = write_synthetic(original, OTHER_SIZE)
    data = original.read_bytes()
    metadata = np.ones(len(data), bool)
    with h5py.File(original, "r") as file:
        chunks = []
        file["frames"].id.chunk_iter(chunks.append)
    for chunk in chunks:
        metadata[chunk.byte_offset : chunk.byte_offset + chunk.size] = False
    no_catalogue = tmp_path / "catalogue.json"
    no_catalogue.write_text(json.dumps({"datasets": []}))
    path = tmp_path / "flipped.h5"
    positions = np.flatnonzero(metadata)
    for position in positions[:: len(positions) // flips]:
        flipped = bytearray(data)
        flipped[position] ^= 0x10
        path.write_bytes(flipped)
        try:
            datasets.verify(path, catalogue_path=str(no_catalogue))
            frames = datasets.load(path, split="all", kind="numpy").batch(np.arange(6))["frame"]
        except DatasetError as error:
            assert str(error).startswith(f"{path}: ") and "\n" not in str(error), position
        else:
            np.testing.assert_array_equal(frames, arrays["frames"])
