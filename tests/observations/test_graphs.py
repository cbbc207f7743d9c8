"""The detector's ONNX graph is exported once per weights file: shipped beside the shipped
weights (checked against the manifest), cached for a user's own, and the same bytes, so the same
keypoints, as the export that used to run on every env build."""

import hashlib
import shutil
import subprocess
import sys

import numpy as np
import pytest

import kpbench
from kpbench.observations import graphs, weights
from kpbench.observations.onnx_detector import OnnxDetector, export_graph

CURRENT = ["cheetah-black-v3", "cheetah-textured-v2", "walker-black-v3", "walker-textured-v2"]


def test_every_shipped_weights_file_has_a_graph_with_its_recorded_sha256():
    recorded = weights.shipped_graphs()
    assert set(recorded) == set(weights.manifest())
    for sha256, folder in weights.manifest().items():
        graph = (weights.SHIPPED / folder / graphs.GRAPH).read_bytes()
        assert hashlib.sha256(graph).hexdigest() == recorded[sha256], folder


@pytest.mark.parametrize("name", CURRENT)
def test_a_shipped_graph_is_the_export_of_its_weights_so_keypoints_are_bit_identical(name):
    folder = weights.SHIPPED / name
    network, _ = weights.load(folder)
    exported = export_graph(network)  # what every env build ran before the graph was shipped
    shipped = (folder / graphs.GRAPH).read_bytes()
    import onnx
    import torch

    if onnx.load_from_string(shipped).producer_version == torch.__version__.split("+")[0]:
        assert shipped == exported  # another torch exports other bytes (scripts/check_floors.sh): the keypoints below
    frames = np.random.default_rng(1).integers(0, 256, (4, 128, 128, 3), dtype=np.uint8)
    in_memory = OnnxDetector(network)(frames)
    from_file = OnnxDetector.from_graph(shipped, network.config)(frames)
    for a, b in zip(in_memory, from_file, strict=True):
        np.testing.assert_array_equal(a, b)


def test_shipped_learned_kp_envs_build_without_torch():
    code = (
        "import sys, kpbench\n"
        "kpbench.make('walker-learned-kp').reset(seed=0)\n"
        "envs = kpbench.make_vec('cheetah-learned-kp', 2)\n"
        "envs.reset(seed=0)\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
        "print('ok')\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]


def _shipped_copy(tmp_path, monkeypatch, name="walker-black-v3"):  # walker-learned-kp pins it
    shutil.copytree(weights.SHIPPED / name, tmp_path / name)
    shutil.copy(weights.MANIFEST, tmp_path / weights.MANIFEST.name)
    monkeypatch.setattr(weights, "SHIPPED", tmp_path)
    monkeypatch.setattr(weights, "MANIFEST", tmp_path / weights.MANIFEST.name)
    return tmp_path / name / graphs.GRAPH


def test_a_shipped_graph_that_is_not_the_recorded_one_is_refused(tmp_path, monkeypatch):
    graph = _shipped_copy(tmp_path, monkeypatch)
    data = bytearray(graph.read_bytes())
    data[-1] ^= 1
    graph.write_bytes(bytes(data))
    with pytest.raises(weights.WeightsError, match=r"is not the \w{12} that the manifest records .*reinstall"):
        kpbench.make("walker-learned-kp")
    graph.unlink()
    with pytest.raises(weights.WeightsError, match=r"unreadable .*reinstall kpbench"):
        kpbench.make("walker-learned-kp")


@pytest.fixture
def own_weights(tmp_path):
    """The shipped walker weights as a user's own folder (not the shipped one): cached, not shipped."""
    folder = tmp_path / "mine"
    shutil.copytree(weights.SHIPPED / "walker-black-v3", folder)
    (folder / graphs.GRAPH).unlink()
    return folder


def _exports(monkeypatch) -> list:
    calls = []
    export = graphs._export

    def counted(folder):
        calls.append(folder)
        return export(folder)

    monkeypatch.setattr(graphs, "_export", counted)
    return calls


def test_own_weights_are_exported_once_into_the_cache(own_weights, monkeypatch):
    calls = _exports(monkeypatch)
    first = kpbench.make("walker-learned-kp", weights=str(own_weights))
    envs = kpbench.make_vec("walker-learned-kp", 3, weights=str(own_weights))
    assert len(calls) == 1  # one export for the four envs
    cached = sorted(p.name for p in graphs.cache_dir().iterdir())
    sha = weights.weights_sha256(own_weights)
    assert len(cached) == 2 and all(p.startswith(sha) for p in cached)
    # the same keypoints as the shipped graph of the same weights
    shipped = kpbench.make("walker-learned-kp")
    for env in (first, shipped):
        env.reset(seed=3)
    np.testing.assert_array_equal(first.render(), shipped.render())
    frame = first.render()[None]
    for a, b in zip(first._provider.detector(frame), shipped._provider.detector(frame), strict=True):
        np.testing.assert_array_equal(a, b)
    envs.close()


@pytest.mark.parametrize("damage", ["graph", "record", "version"])
def test_a_cached_graph_that_does_not_match_its_record_is_exported_again(own_weights, monkeypatch, damage):
    kpbench.make("walker-learned-kp", weights=str(own_weights))
    (graph,) = graphs.cache_dir().glob("*.onnx")
    (record,) = graphs.cache_dir().glob("*.json")
    good = graph.read_bytes()
    if damage == "graph":
        graph.write_bytes(good[:-1] + bytes([good[-1] ^ 1]))
    elif damage == "record":
        record.write_text("{not json")
    else:
        monkeypatch.setattr(graphs, "__version__", "0.0.0-other")
    calls = _exports(monkeypatch)
    kpbench.make("walker-learned-kp", weights=str(own_weights))
    assert len(calls) == 1 and graph.read_bytes() == good
