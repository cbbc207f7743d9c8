import json
import os
import re
from pathlib import Path

import pytest

from kpbench import datasets
from kpbench.datasets import DatasetError, catalogue, sources
from kpbench.fileio import file_sha256

REPOSITORY = Path(__file__).resolve().parents[2]


def test_the_shipped_catalogue_names_the_standard_datasets():
    entries = catalogue.load()
    v0 = {f"{d}-{b}-10k-v0" for d in ("cheetah", "walker") for b in ("black", "textured")}
    assert v0 <= set(entries)
    for name in v0:
        assert entries[name].frames == 10000 and entries[name].collect_command.startswith("kpbench data collect")
        assert set(entries[name].plan.sources) == {"random", "pose"}
    for domain in ("cheetah", "walker"):
        for background in ("black", "textured"):
            assert f"{domain}-{background}-30k-v1" in entries and f"{domain}-{background}-policy-8k-v1" in entries
        for other in ("textured-heldout", "default"):
            assert {f"{domain}-{other}-4k-v1", f"{domain}-{other}-policy-8k-v1"} <= set(entries)


def _policies(entry) -> set[str]:
    return {s.removeprefix("policy:").rpartition("@")[0] for s in entry.plan.sources if s.startswith("policy:")}


def test_the_policy_splits_use_policies_no_training_set_saw_and_that_ship_with_the_repository():
    entries = catalogue.load()
    training = set().union(*(_policies(e) for n, e in entries.items() if "-30k-" in n))
    held_out = set().union(*(_policies(e) for n, e in entries.items() if "-policy-" in n))
    assert training and held_out and not training & held_out
    assert all((REPOSITORY / path).is_file() for path in training | held_out)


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


OFFLINE = [
    f"{d}-{b}-offline-{q}-50k-v0"
    for d in ("cheetah", "walker")
    for b in ("black", "textured")
    for q in ("random", "medium", "expert")
]


def test_the_offline_datasets_are_whole_episodes_of_three_qualities_from_shipped_policies():
    entries = catalogue.load()
    assert set(OFFLINE) <= set(entries)
    for name in OFFLINE:
        entry = entries[name]
        assert entry.plan.episode_steps == 1001 and entry.frames == 50 * 1001, name
        for path, sha256 in entry.policies:
            assert datasets.catalogue.file_sha256(REPOSITORY / path) == sha256, f"{name}: {path} changed"
        assert len(entry.policies) == sum(s.startswith("policy:") for s in entry.plan.sources)
    for domain in ("cheetah", "walker"):
        for background in ("black", "textured"):
            means = [
                entries[f"{domain}-{background}-offline-{q}-50k-v0"].mean_return for q in ("random", "medium", "expert")
            ]
            assert means == sorted(means) and means[0] < 0.5 * means[2], (domain, background, means)


def test_each_offline_dataset_has_its_card_and_the_card_names_its_file():
    entries = catalogue.load()
    for name in OFFLINE:
        card = (REPOSITORY / "docs" / "cards" / f"{name}.md").read_text()
        assert card.startswith("---\npretty_name: ") and entries[name].sha256 in card
        assert entries[name].state_sha256 in card and f"{entries[name].mean_return:.2f}"[:-1] in card
        for _, sha256 in entries[name].policies:
            assert sha256 in card


def _entry_named(name: str) -> dict:
    raw = json.loads(catalogue.CATALOGUE.read_text())["datasets"][0]
    return {**raw, "name": name, "urls": []}


@pytest.mark.parametrize("name", ["../../somewhere/results", "a/b", "..", "x..y", ".hidden", "-flag", "", "a b"])
def test_a_catalogue_entry_whose_name_leaves_the_cache_is_refused_and_nothing_is_touched(tmp_path, name):
    """An entry named ``../../somewhere/results`` made ``get`` delete the user's file at that
    path (a cached file that failed verification) and write the download there."""
    home = Path(os.environ["KPBENCH_HOME"])
    victim = (home / "datasets" / f"{name}.h5").resolve()
    if victim.parent != (home / "datasets").resolve():  # the user's own file, outside the cache
        victim.parent.mkdir(parents=True, exist_ok=True)
        victim.write_bytes(b"the user's results")
    path = tmp_path / "catalogue.json"
    path.write_text(json.dumps({"datasets": [_entry_named(name)]}))
    with pytest.raises(DatasetError, match=re.escape("is not a dataset name")) as caught:
        datasets.get(name, catalogue_path=str(path), progress=False)
    assert f"{path}: datasets[0]: field 'name'" in str(caught.value) and "\n" not in str(caught.value)
    if victim.parent != (home / "datasets").resolve():
        assert victim.read_bytes() == b"the user's results"
        assert sorted(p.name for p in victim.parent.iterdir()) == [victim.name]


@pytest.mark.parametrize("name", ["../../somewhere/results", "/etc/passwd", "a/../b", "..\\x"])
def test_a_name_the_user_passes_is_checked_before_any_path_is_made(name):
    for call in (lambda: datasets.get(name), lambda: catalogue.cache_path(name)):
        with pytest.raises(DatasetError, match=re.escape("is not a dataset name")):
            call()


def test_every_shipped_name_is_a_dataset_name():
    for name in catalogue.load():
        assert catalogue.check_name(name) == name and catalogue.cache_path(name).parent == catalogue.cache_dir()


# The policies the catalogue collects with ship with the package, addressed by sha256 (issue 32 item 2).


def test_every_policy_the_catalogue_collects_with_is_recorded_by_sha256_and_ships(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the repository: its relative policy paths lead nowhere here
    entries = catalogue.load()
    for name, entry in entries.items():
        assert {path for path, _ in entry.policies} == _policies(entry), f"{name}: a policy source has no sha256"
        files = entry.policy_files()
        for path, sha256 in entry.policies:
            assert files[path] == sources.shipped_policy(sha256) and file_sha256(files[path]) == sha256, name
    assert sum(1 for entry in entries.values() if entry.policies) >= 20


def test_a_policy_neither_shipped_nor_at_hand_is_one_line(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plan = datasets.Plan("walker-joints", 42, ("policy:gone.onnx@0",), 0, 21)
    entry = catalogue.Entry("x", "", plan, (), "0" * 64, "0" * 64, 1, 42, (("gone.onnx", "e" * 64),))
    with pytest.raises(
        DatasetError, match=r"policy gone.onnx \(sha256 eeeeeeeeeeee…\) is not shipped with this kpbench"
    ):
        entry.policy_files()


def test_get_generate_outside_the_clone_collects_with_the_shipped_policies(action_dataset, tmp_path, monkeypatch):
    """It failed: "the standard datasets' policies are the repository's baselines/policies"."""
    monkeypatch.chdir(REPOSITORY)
    entry = datasets.publish(action_dataset)  # a policy source: its sha256 is recorded
    assert entry["policies"] == {
        "baselines/policies/walker-joints-v0-seed0.onnx": file_sha256(
            REPOSITORY / "baselines" / "policies" / "walker-joints-v0-seed0.onnx"
        )
    }
    path = tmp_path / "catalogue.json"
    path.write_text(json.dumps({"datasets": [entry]}))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    got = datasets.get(entry["name"], generate=True, progress=False, catalogue_path=str(path))
    assert file_sha256(got) == entry["sha256"]  # the catalogue's bytes
    assert list(elsewhere.iterdir()) == []


def test_a_name_with_a_trailing_newline_is_not_a_dataset_name():
    """``$`` matches before a final newline; the whole name must match."""
    with pytest.raises(DatasetError, match="not a dataset name"):
        catalogue.check_name("walker-black-10k-v0\n")
