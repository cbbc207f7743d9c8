import json
import logging
import shutil

import pytest

from kpbench import datasets
from kpbench.datasets import DatasetError, catalogue, schema
from kpbench.fileio import file_sha256

from conftest import SMALL


def _catalogue(tmp_path, file, urls, sha256=None, size=None, name="small-v0"):
    entry = datasets.publish(file, tuple(urls))
    entry["name"] = name
    if sha256:
        entry["sha256"] = sha256
    if size:
        entry["size"] = size
    path = tmp_path / "catalogue.json"
    path.write_text(json.dumps({"datasets": [entry]}))
    return str(path), entry


def _cache_is_clean(name="small-v0"):
    final = catalogue.cache_path(name)
    return not final.exists() and not final.with_name(final.name + ".part").exists()


def test_download_and_verify(small_dataset, http_server, tmp_path):
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, entry = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/small-v0.h5"])
    got = datasets.get("small-v0", catalogue_path=path, progress=False)
    assert got == catalogue.cache_path("small-v0") and file_sha256(got) == entry["sha256"]
    assert datasets.verify(got, catalogue_path=path)["catalogue"] == "sha256 matches the catalogue"
    requests = len(http_server.requests)
    assert datasets.get("small-v0", catalogue_path=path, progress=False) == got  # reused, not fetched
    assert len(http_server.requests) == requests


def test_resume_after_a_transfer_cut_mid_file(small_dataset, http_server, tmp_path):
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, entry = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/cut/small-v0.h5"])
    got = datasets.get("small-v0", catalogue_path=path, progress=False)
    assert file_sha256(got) == entry["sha256"]
    (_, first_range), (_, second_range) = http_server.requests[:2]
    assert first_range is None and second_range == f"bytes={entry['size'] // 2}-"


def test_mirror_override_comes_first(small_dataset, http_server, tmp_path, monkeypatch):
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, _ = _catalogue(tmp_path, small_dataset, ["http://127.0.0.1:1/never/small-v0.h5"])
    monkeypatch.setenv("KPBENCH_DATA_URL", http_server.url)
    assert datasets.get("small-v0", catalogue_path=path, progress=False).exists()
    assert http_server.requests[0][0] == "/small-v0.h5"


def test_file_urls_work(small_dataset, tmp_path):
    path, _ = _catalogue(tmp_path, small_dataset, [small_dataset.as_uri()])
    assert datasets.get("small-v0", catalogue_path=path, progress=False).exists()


def test_hash_mismatch_leaves_no_file(small_dataset, http_server, tmp_path):
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, _ = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/small-v0.h5"], sha256="0" * 64)
    with pytest.raises(DatasetError, match="sha256 or size mismatch"):
        datasets.get("small-v0", catalogue_path=path, progress=False)
    assert _cache_is_clean()


def test_404_offers_the_command_that_regenerates(small_dataset, http_server, tmp_path):
    path, _ = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/missing.h5"])
    with pytest.raises(DatasetError, match="HTTP 404") as caught:
        datasets.get("small-v0", catalogue_path=path, progress=False)
    assert "kpbench data get small-v0 --generate" in str(caught.value) and "\n" not in str(caught.value)
    assert _cache_is_clean()


def test_unreachable_host(small_dataset, tmp_path):
    path, _ = _catalogue(tmp_path, small_dataset, ["http://127.0.0.1:1/small-v0.h5"])
    with pytest.raises(DatasetError, match=r"could not download small-v0\.h5"):
        datasets.get("small-v0", catalogue_path=path, progress=False)
    assert _cache_is_clean()


def test_generate_where_no_url_answers(small_dataset, tmp_path):
    path, entry = _catalogue(tmp_path, small_dataset, [])
    got = datasets.get("small-v0", generate=True, catalogue_path=path, progress=False)
    with schema.open_checked(got) as file:
        assert file.attrs["state_sha256"] == entry["state_sha256"]
        assert file.attrs["command"] == SMALL.command


def test_a_corrupted_cache_file_is_fetched_again(small_dataset, http_server, tmp_path):
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, entry = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/small-v0.h5"])
    final = catalogue.cache_path("small-v0")
    final.parent.mkdir(parents=True)
    final.write_bytes(small_dataset.read_bytes()[: entry["size"] // 3])  # what D4RL would reuse
    assert file_sha256(datasets.get("small-v0", catalogue_path=path, progress=False)) == entry["sha256"]


def _cache_a_local_build(small_dataset, tmp_path):
    """``small_dataset`` in the cache as a local build: the catalogue's sha256 is another
    machine's (another GL driver's frames), its state digest the file's."""
    path, entry = _catalogue(tmp_path, small_dataset, [], sha256="0" * 64)
    cached = catalogue.cache_path("small-v0")
    cached.parent.mkdir(parents=True)
    shutil.copyfile(small_dataset, cached)
    return path, entry, cached


def test_get_checks_a_cached_local_build_to_the_last_frame(small_dataset, tmp_path, caplog, corrupt_frame):
    """A local build with a damaged frame was returned by get as sound."""
    path, entry, cached = _cache_a_local_build(small_dataset, tmp_path)
    corrupt_frame(cached, entry["frames"] - 1)
    with caplog.at_level(logging.WARNING), pytest.raises(DatasetError, match="could not download"):
        datasets.get("small-v0", catalogue_path=path, progress=False)  # no URL to fetch it again from
    assert f"frame {entry['frames'] - 1} is corrupted" in caplog.text and not cached.exists()


def test_get_trusts_a_verified_cached_file_until_it_changes(small_dataset, tmp_path, monkeypatch, corrupt_frame):
    """get hashed the whole cached file each time; now once, and again only once it changed."""
    path, _, cached = _cache_a_local_build(small_dataset, tmp_path)
    hashed = []
    monkeypatch.setattr(datasets, "file_sha256", lambda p, sha256=datasets.file_sha256: hashed.append(p) or sha256(p))
    for _ in range(3):
        assert datasets.get("small-v0", catalogue_path=path, progress=False) == cached
    assert hashed == [cached]
    corrupt_frame(cached, 0)
    with pytest.raises(DatasetError, match="could not download"):
        datasets.get("small-v0", catalogue_path=path, progress=False)
