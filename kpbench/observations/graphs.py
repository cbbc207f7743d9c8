"""The ONNX graph a learned-kp env runs its detector from, exported once per weights file.

Exporting a detector takes torch and about a second; it used to happen on every env build (nine
times for ``make_vec(..., 8)``). Now the graph comes from, in this order:

- the shipped graph: ``detector.onnx`` beside each shipped ``detector.safetensors``, its sha256
  recorded in ``shipped/manifest.json`` and checked on every load (a graph that does not match
  is refused: the package is damaged). The shipped tasks never need torch, so a scoring worker
  builds a learned-kp env without it.
- the cache, for other weights (``weights=FOLDER``): ``$KPBENCH_HOME/detectors`` (default
  ``~/.cache/kpbench/detectors``), one graph per weights sha256 and detector config, beside a
  record of its own sha256, the weights' and the kpbench version that exported it. A graph that
  does not match its record, or was exported by another kpbench, is exported again.
- an export with torch, written to the cache.

The graph is the same bytes that the in-memory export gave, so observations are unchanged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

from kpbench.architecture import DetectorConfig
from kpbench.fileio import atomic_path, write_json_atomic
from kpbench.observations import weights
from kpbench.version import __version__

GRAPH = "detector.onnx"


def cache_dir() -> Path:
    """``$KPBENCH_HOME`` (default ``~/.cache/kpbench``) / detectors."""
    return Path(os.environ.get("KPBENCH_HOME") or Path.home() / ".cache" / "kpbench") / "detectors"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _export(folder: Path) -> bytes:
    """The graph of the detector in ``folder``, exported with torch after ``weights.load``'s checks."""
    from kpbench.observations.onnx_detector import export_graph

    network, _ = weights.load(folder)
    return export_graph(network)


def write_graph(folder: str | os.PathLike) -> str:
    """Exports the detector in ``folder`` to ``folder``/``detector.onnx`` (as shipped); its sha256."""
    graph = _export(Path(folder))
    with atomic_path(Path(folder) / GRAPH) as temporary:
        temporary.write_bytes(graph)
    return _sha256(graph)


def _shipped(folder: Path, weights_sha256: str) -> Path | None:
    """The shipped graph file for these weights when ``folder`` is their shipped folder."""
    name = weights.manifest().get(weights_sha256)
    if name is None or weights_sha256 not in weights.shipped_graphs():
        return None
    shipped = weights.SHIPPED / name
    return shipped / GRAPH if folder.resolve() == shipped.resolve() else None


def _cache_paths(weights_sha256: str, config: DetectorConfig) -> tuple[Path, Path]:
    # the config is in the key too: a card can read the same weights at another frame size
    key = _sha256(json.dumps(dataclasses.asdict(config), sort_keys=True).encode())[:16]
    stem = cache_dir() / f"{weights_sha256}-{key}"
    return stem.with_suffix(".onnx"), stem.with_suffix(".json")


def _record(weights_sha256: str, config: DetectorConfig, graph: bytes) -> dict:
    return {
        "weights_sha256": weights_sha256,
        "config": dataclasses.asdict(config),
        "graph_sha256": _sha256(graph),
        "kpbench": __version__,
    }


def _cached(graph_path: Path, record_path: Path, weights_sha256: str, config: DetectorConfig) -> bytes | None:
    """The cached graph, where it and its record are intact and match these weights and this kpbench."""
    try:
        graph = graph_path.read_bytes()
        record = json.loads(record_path.read_text())
    except (OSError, ValueError):
        return None
    return graph if record == _record(weights_sha256, config, graph) else None


def detector_graph(folder: str | os.PathLike, weights_sha256: str, config: DetectorConfig) -> bytes:
    """The serialized ONNX graph of the detector in ``folder`` (weights ``weights_sha256``,
    architecture ``config``): shipped, cached, or exported now and cached (see the module's
    docstring). Raises ``weights.WeightsError`` for a shipped graph that is not the one recorded."""
    folder = Path(folder)
    shipped = _shipped(folder, weights_sha256)
    if shipped is not None:
        try:
            graph = shipped.read_bytes()
        except OSError as error:
            raise weights.WeightsError(f"{shipped}: unreadable ({error.strerror}); reinstall kpbench") from None
        recorded = weights.shipped_graphs()[weights_sha256]
        if _sha256(graph) != recorded:
            raise weights.WeightsError(
                f"{shipped}: sha256 {_sha256(graph)[:12]} is not the {recorded[:12]} that the manifest records "
                "(corrupted or replaced): reinstall kpbench"
            )
        return graph
    graph_path, record_path = _cache_paths(weights_sha256, config)
    graph = _cached(graph_path, record_path, weights_sha256, config)
    if graph is not None:
        return graph
    graph = _export(folder)
    try:
        graph_path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(graph_path) as temporary:
            temporary.write_bytes(graph)
        write_json_atomic(record_path, _record(weights_sha256, config, graph))
    except OSError:
        pass  # a read-only home: the graph still serves this env, and is exported again next time
    return graph
