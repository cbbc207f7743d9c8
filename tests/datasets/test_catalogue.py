import json

import pytest

from kpbench import datasets
from kpbench.datasets import DatasetError, catalogue


def test_the_shipped_catalogue_names_the_standard_datasets():
    entries = catalogue.load()
    assert {"cheetah-black-10k-v0", "walker-black-10k-v0", "cheetah-textured-10k-v0", "walker-textured-10k-v0"} <= set(
        entries
    )
    for entry in entries.values():
        assert entry.frames == 10000 and entry.collect_command.startswith("kpbench data collect")
        assert set(entry.plan.sources) == {"random", "pose"}


def test_publish_gives_an_entry_the_catalogue_accepts(small_dataset, tmp_path):
    entry = datasets.publish(small_dataset, ("https://example.org/small.h5",))
    path = tmp_path / "catalogue.json"
    path.write_text(json.dumps({"datasets": [entry]}))
    loaded = catalogue.load(path)["small"]
    assert loaded.sha256 == entry["sha256"] and loaded.size == small_dataset.stat().st_size


def _valid(small_dataset):
    return datasets.publish(small_dataset)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda e: e.pop("sha256"), "missing field 'sha256'"),
        (lambda e: e.update(sha256="abc"), "64 lowercase hex"),
        (lambda e: e.update(size="12"), "'size' must be int"),
        (lambda e: e.update(urls=["ftp://host/file.h5"]), "http"),
        (lambda e: e["collect"].update(task="walker-jump"), "bad collect section"),
        (lambda e: e["collect"].update(sources=["teleport"]), "bad collect section"),
        (lambda e: e.update(frames=3), "'frames' must equal"),
    ],
)
def test_malformed_entries_are_named(small_dataset, tmp_path, change, message):
    entry = _valid(small_dataset)
    change(entry)
    path = tmp_path / "catalogue.json"
    path.write_text(json.dumps({"datasets": [entry]}))
    with pytest.raises(DatasetError, match=message) as caught:
        catalogue.load(path)
    assert str(path) in str(caught.value)


@pytest.mark.parametrize("text", ["{not json", "[]", '{"datasets": {}}'])
def test_malformed_catalogue_files(tmp_path, text):
    path = tmp_path / "catalogue.json"
    path.write_text(text)
    with pytest.raises(DatasetError, match="catalogue"):
        catalogue.load(path)


def test_unknown_dataset_names_the_closest():
    with pytest.raises(DatasetError, match="walker-black-10k-v0"):
        datasets.get("walker-blak-10k-v0")
