import json
import logging
import shutil

import pytest

from kpbench import datasets
from kpbench.datasets import DatasetError, catalogue, collection, download, schema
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
    with pytest.raises(DatasetError, match="sha256 mismatch"):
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


def test_a_download_stops_at_the_catalogue_size(small_dataset, http_server, tmp_path):
    """A server that goes on past the file (no Content-Length): the download took all 64 MB of
    it before checking; it now stops at the catalogue's size."""
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, entry = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/long/small-v0.h5"])
    assert file_sha256(datasets.get("small-v0", catalogue_path=path, progress=False)) == entry["sha256"]
    assert http_server.sent_past_the_end < 32 << 20  # what the socket buffers took, at most


def test_a_server_announcing_another_size_is_refused_before_any_byte(small_dataset, http_server, tmp_path):
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, _ = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/small-v0.h5"], size=1000)
    with pytest.raises(DatasetError, match=f"serves {small_dataset.stat().st_size} bytes, not the catalogue's 1000"):
        datasets.get("small-v0", catalogue_path=path, progress=False)
    assert _cache_is_clean()


@pytest.mark.parametrize(
    "limits, reason",
    [({"MIN_RATE": 1000, "RATE_WINDOW_SECONDS": 0.3}, "below 1 kB/s"), ({"DEADLINE_SECONDS": 0.5}, "past the 0.5 s")],
)
def test_a_trickle_stops_keeps_its_part_and_the_next_get_resumes(
    small_dataset, http_server, tmp_path, monkeypatch, limits, reason
):
    """A byte every 20 ms: the download waited for it without end (here the server gives up
    after 2 s); it now stops below the minimum rate or past the deadline, keeping the .part."""
    for name, value in limits.items():
        monkeypatch.setattr(download, name, value, raising=False)  # older code: a failure, not an error
    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, entry = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/slow/small-v0.h5"])
    partial = catalogue.cache_path("small-v0").with_name("small-v0.h5.part")
    with pytest.raises(DatasetError, match=reason) as caught:
        datasets.get("small-v0", catalogue_path=path, progress=False)
    kept = partial.stat().st_size
    assert 0 < kept < 100 and f"{kept} of {entry['size']} bytes are kept in {partial}" in str(caught.value)
    assert file_sha256(datasets.get("small-v0", catalogue_path=path, progress=False)) == entry["sha256"]
    assert http_server.requests[-1] == ("/slow/small-v0.h5", f"bytes={kept}-")


def test_a_mirror_that_is_not_a_url_still_lets_get_generate(small_dataset, tmp_path, monkeypatch):
    """KPBENCH_DATA_URL=notaurl raised urllib's ValueError out of get, --generate or not."""
    path, _ = _catalogue(tmp_path, small_dataset, [])
    monkeypatch.setenv("KPBENCH_DATA_URL", "notaurl")
    with pytest.raises(DatasetError, match=r"notaurl/small-v0\.h5: not an http\(s\):// or file:// URL") as caught:
        datasets.get("small-v0", catalogue_path=path, progress=False)
    assert "set KPBENCH_DATA_URL to a mirror's URL" in str(caught.value) and "--generate" in str(caught.value)
    collected = []

    def collect(plan, out, **options):  # as collection would, in a fraction of the time
        collected.append(out)
        return shutil.copyfile(small_dataset, out)

    monkeypatch.setattr(collection, "collect", collect)
    assert datasets.get("small-v0", generate=True, catalogue_path=path, progress=False) == collected[0]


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


def test_two_gets_of_one_name_at_once_both_succeed_and_download_once(small_dataset, http_server, tmp_path, caplog):
    """Two ``get``s at once appended to one ``.part``, and one reported a sha256 mismatch that was
    not there. Now the second waits for the first (a lock beside the cache file) and reuses its
    verified file."""
    import threading

    shutil.copyfile(small_dataset, http_server.root / "small-v0.h5")
    path, entry = _catalogue(tmp_path, small_dataset, [f"{http_server.url}/paced/small-v0.h5"])
    start, results = threading.Barrier(2), {}

    def get(index: int) -> None:
        start.wait()
        try:
            results[index] = datasets.get("small-v0", catalogue_path=path, progress=False)
        except DatasetError as error:
            results[index] = error

    threads = [threading.Thread(target=get, args=(i,)) for i in range(2)]
    with caplog.at_level(logging.WARNING, logger="kpbench.datasets"):
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(60)
    assert results == {0: catalogue.cache_path("small-v0"), 1: catalogue.cache_path("small-v0")}, results
    assert file_sha256(results[0]) == entry["sha256"] and len(http_server.requests) == 1
    assert "another kpbench is getting small-v0; waiting for it" in caplog.text
