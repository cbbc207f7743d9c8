"""``kpbench data publish --out``: a folder that a static host serves and the catalogue downloads
from, verified, and whose cards tell what each dataset is."""

import hashlib
import json

import pytest

from kpbench import datasets
from kpbench.cli import main
from kpbench.datasets import catalogue, publishing
from kpbench.errors import InvalidArgumentError, WriteError
from tests.datasets.conftest import POLICY
from tests.test_fileio import file_size_limit


@pytest.fixture
def folder(tmp_path, action_dataset):
    out = tmp_path / "site"
    assert main(["data", "publish", str(action_dataset), "--out", str(out), "--url-base", out.as_uri()]) == 0
    return out


def test_the_folder_holds_the_files_their_sums_cards_and_catalogue(folder, action_dataset):
    assert sorted(p.name for p in folder.iterdir()) == ["SHA256SUMS", "actions.h5", "actions.md", "catalogue.json"]
    (line,) = (folder / "SHA256SUMS").read_text().splitlines()
    digest, name = line.split("  ")
    assert (
        hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest == datasets.publish(action_dataset)["sha256"]
    )
    card = (folder / "actions.md").read_text()
    front, body = card.split("---\n")[1], card.split("---\n", 2)[2]
    assert "task_categories:\n- reinforcement-learning" in front and "pretty_name: actions" in front
    returns = datasets.episodes.returns_by_source(action_dataset)
    assert f"{sum(returns[POLICY]) / 2:.2f}"[:-1] in body and digest in body
    policy_sha = hashlib.sha256(open(POLICY.removeprefix("policy:").rpartition("@")[0], "rb").read()).hexdigest()
    assert policy_sha in body


def test_the_catalogue_downloads_from_the_published_urls_and_verifies(folder, tmp_path, monkeypatch):
    monkeypatch.setenv("KPBENCH_HOME", str(tmp_path / "home"))
    entries = catalogue.load(folder / "catalogue.json")
    assert entries["actions"].urls == ((folder / "actions.h5").as_uri(),)
    assert entries["actions"].mean_return is not None and dict(entries["actions"].policies)
    path = datasets.get("actions", catalogue_path=str(folder / "catalogue.json"), progress=False)
    assert path.read_bytes() == (folder / "actions.h5").read_bytes()
    # A host that serves other bytes is caught before anything reaches the cache.
    (folder / "actions.h5").write_bytes(b"not a dataset")
    path.unlink()
    with pytest.raises(datasets.DatasetError):
        datasets.get("actions", catalogue_path=str(folder / "catalogue.json"), progress=False)
    assert not path.exists()


def test_a_folder_in_use_and_bad_urls_are_refused(folder, action_dataset, tmp_path, capsys):
    assert main(["data", "publish", str(action_dataset), "--out", str(folder)]) != 0
    assert "not an empty folder" in capsys.readouterr().err
    with pytest.raises(InvalidArgumentError, match="--url-base"):
        publishing.publish_folder([action_dataset], tmp_path / "new", url_base="ftp://host/")
    assert not (tmp_path / "new").exists()


def test_a_damaged_file_is_not_published(dataset_copy, corrupt_frame, tmp_path):
    corrupt_frame(dataset_copy, 7)
    with pytest.raises(datasets.DatasetError, match="frame 7"):
        publishing.publish_folder([dataset_copy], tmp_path / "site")
    assert not (tmp_path / "site").exists() and not list(tmp_path.glob(".site*"))


def test_a_policy_that_changed_is_refused_before_a_local_collection(tmp_path):
    entry = catalogue.Entry(
        "x",
        "",
        datasets.Plan("walker-joints", 42, (POLICY,), 0, 21),
        (),
        "0" * 64,
        "0" * 64,
        1,
        42,
        ((POLICY.removeprefix("policy:").rpartition("@")[0], "f" * 64),),
    )
    with pytest.raises(datasets.DatasetError, match="not the one it was collected with"):
        entry.check_policies()


def test_publish_without_out_still_prints_one_entry(action_dataset, capsys):
    assert main(["data", "publish", str(action_dataset)]) == 0
    entry = json.loads(capsys.readouterr().out)
    assert entry["returns"]["episodes"] == 4 and len(entry["policies"]) == 1


def test_a_file_size_limit_during_publish_is_one_line_and_leaves_no_folder(tmp_path, action_dataset):
    """A full disk during ``publish --out`` ended in a raw OSError traceback."""
    out = tmp_path / "site"
    with pytest.raises(WriteError) as caught, file_size_limit(action_dataset.stat().st_size // 2):
        publishing.publish_folder([action_dataset], out)
    size, limit = action_dataset.stat().st_size, action_dataset.stat().st_size // 2
    assert str(caught.value) == (
        f"{out}: the file size limit of this process ({limit / 1e3:.1f} kB, `ulimit -f`) stopped the write; "
        f"it needs about {size / 1e3:.1f} kB; raise the limit (`ulimit -f unlimited`) or write less"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == []
