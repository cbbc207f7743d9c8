"""Keypoint-detector weights: safetensors beside a JSON card, never a pickle; and the weights that
kpbench ships, addressed by content.

``shipped/manifest.json`` maps each shipped weights file's sha256 to its folder, so the pin of a
task version (``TaskSpec.weights_sha256``) alone finds its file, and to the sha256 of the ONNX
graph exported from them (``detector.onnx`` beside them; ``graphs``). Torch is imported only by
``save``, ``load`` and ``add_to_manifest``; ``read_card`` checks a detector's card without it.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kpbench.architecture import DetectorConfig
from kpbench.errors import KpbenchError
from kpbench.fileio import atomic_path, file_sha256, load_torch_state, write_json_atomic

if TYPE_CHECKING:
    from kpbench.observations.network import KeypointDetector

WEIGHTS, CONFIG = "detector.safetensors", "detector.json"
SHIPPED = Path(__file__).with_name("shipped")
MANIFEST = SHIPPED / "manifest.json"


class WeightsError(KpbenchError, ValueError):
    """Detector weights that are missing, malformed, not the pinned ones, or do not fit their card."""


def weights_file(folder: str | os.PathLike) -> Path:
    """The weights file of a detector given as its folder or as the file itself."""
    path = Path(folder)
    path = path / WEIGHTS if path.is_dir() else path
    if not path.is_file():
        raise WeightsError(f"{folder}: no detector weights there (expected a folder with {WEIGHTS})")
    return path


def weights_sha256(folder: str | os.PathLike) -> str:
    """sha256 of a detector's weights file (``folder`` is its folder or the file)."""
    return file_sha256(weights_file(folder))


def manifest() -> dict[str, str]:
    """sha256 -> folder name (in ``SHIPPED``) of every weights file kpbench ships."""
    return dict(json.loads(MANIFEST.read_text())["weights"])


def shipped_graphs() -> dict[str, str]:
    """weights sha256 -> sha256 of the ONNX graph (``detector.onnx``) shipped beside those weights."""
    return dict(json.loads(MANIFEST.read_text()).get("graphs", {}))


def shipped(sha256: str) -> Path:
    """The folder of the shipped weights whose file has ``sha256``."""
    folder = manifest().get(sha256)
    if folder is None:
        raise WeightsError(
            f"no shipped detector weights have sha256 {sha256[:12]}: reinstall kpbench, or pass weights=FOLDER"
        )
    return SHIPPED / folder


def add_to_manifest(folder: str | os.PathLike) -> str:
    """Lists a folder of ``SHIPPED`` in the manifest under its weights' sha256, exporting its
    ONNX graph beside them (``detector.onnx``, needs torch) and recording the graph's sha256;
    returns the weights' sha256."""
    from kpbench.observations.graphs import write_graph

    folder = Path(folder)
    if folder.resolve().parent != SHIPPED.resolve():
        raise WeightsError(f"{folder}: shipped weights live directly in {SHIPPED}")
    digest = weights_sha256(folder)
    graph_digest = write_graph(folder)
    entries = {"weights": {**manifest(), digest: folder.name}, "graphs": {**shipped_graphs(), digest: graph_digest}}
    write_json_atomic(MANIFEST, {"format": 1, **entries}, end="\n")
    return digest


def card(folder: str | os.PathLike) -> dict[str, Any]:
    """A detector's card (``detector.json``: its config, sha256, training and quality records),
    read without torch."""
    path = Path(folder)
    path = (path if path.is_dir() else path.parent) / CONFIG
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise WeightsError(f"{path}: unreadable detector card ({error})") from None


def save(detector: KeypointDetector, directory: str | os.PathLike, card: dict[str, Any] | None = None) -> Path:
    """Writes ``detector.safetensors`` and ``detector.json`` (config, sha256, and ``card``);
    returns the weights file's path."""
    from safetensors.torch import save_file

    directory = Path(directory)
    state = {name: tensor.detach().contiguous() for name, tensor in detector.state_dict().items()}
    with atomic_path(directory / WEIGHTS) as temporary:
        save_file(state, str(temporary))
        digest = file_sha256(temporary)
    meta = {"config": dataclasses.asdict(detector.config), "sha256": digest, **(card or {})}
    write_json_atomic(directory / CONFIG, meta)
    return directory / WEIGHTS


def read_card(path: str | os.PathLike) -> tuple[dict[str, Any], DetectorConfig]:
    """The card of a detector (a directory or its ``detector.safetensors``) and its config, read
    without torch; refuses a folder without both files, a weights file whose sha256 is not the
    card's, or a config that is not one."""
    path = Path(path)
    if not path.exists():
        raise WeightsError(f"{path}: no such detector (expected a folder with {WEIGHTS} and {CONFIG})")
    directory = path if path.is_dir() else path.parent
    weights, config = directory / WEIGHTS, directory / CONFIG
    if not weights.is_file() or not config.is_file():
        raise WeightsError(f"{directory}: expected {WEIGHTS} and {CONFIG} there")  # a folder without them
    meta = card(directory)
    _check_sha256(weights, meta)
    try:
        return meta, DetectorConfig(**meta["config"])
    except (ValueError, KeyError, TypeError) as error:
        raise WeightsError(f"{config}: not a detector config ({str(error).splitlines()[0]})") from None


def load(path: str | os.PathLike) -> tuple[KeypointDetector, dict[str, Any]]:
    """A detector (in eval mode) from a directory or its ``detector.safetensors``, and its card.
    Refuses what ``read_card`` refuses, and a file that is not safetensors, that does not fit the
    card's config, or that holds NaN or infinite values."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from kpbench.observations.network import KeypointDetector

    meta, config = read_card(path)
    weights = weights_file(path)
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError) as error:
        raise WeightsError(f"{weights}: not a readable safetensors file ({str(error).splitlines()[0]})") from None
    broken = sorted(
        name for name, tensor in state.items() if tensor.is_floating_point() and not tensor.isfinite().all()
    )
    if broken:
        raise WeightsError(
            f"{weights}: NaN or infinite values in {len(broken)} tensors ({broken[0]}, ...): train it again"
        )
    try:
        detector = KeypointDetector(config)
        detector.load_state_dict(state)
    except (ValueError, KeyError, TypeError, RuntimeError) as error:
        raise WeightsError(f"{weights}: not weights for its {CONFIG} ({str(error).splitlines()[0]})") from None
    return detector.eval(), meta


def _check_sha256(weights: Path, meta: Any) -> None:
    """Refuses a weights file that is not the one its card describes (corrupted, or replaced)."""
    recorded = meta.get("sha256") if isinstance(meta, dict) else None
    if not isinstance(recorded, str):
        raise WeightsError(f"{weights.with_name(CONFIG)}: no sha256 of its weights; write it with weights.save")
    digest = file_sha256(weights)
    if digest != recorded:
        raise WeightsError(
            f"{weights}: sha256 {digest[:12]} is not the {recorded[:12]} that its {CONFIG} records (corrupted or "
            "replaced): restore the file, or save the detector again"
        )


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """A training checkpoint, read with ``weights_only=True``: a file that holds code is refused."""
    return load_torch_state(path, WeightsError)
