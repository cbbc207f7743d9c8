"""Saving and loading detector weights: safetensors beside a JSON config, never a pickle."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from safetensors.torch import load_file, save_file

from kpbench.detector.model import DetectorConfig, KeypointDetector
from kpbench.errors import KpbenchError
from kpbench.fileio import atomic_path, file_sha256, load_torch_state, write_json_atomic

WEIGHTS, CONFIG = "detector.safetensors", "detector.json"


class WeightsError(KpbenchError):
    """Detector weights that are missing, malformed or do not fit their config."""


def save(detector: KeypointDetector, directory: str | os.PathLike, card: dict[str, Any] | None = None) -> Path:
    """Writes ``detector.safetensors`` and ``detector.json`` (config, sha256, and ``card``)."""
    directory = Path(directory)
    state = {name: tensor.detach().contiguous() for name, tensor in detector.state_dict().items()}
    with atomic_path(directory / WEIGHTS) as temporary:
        save_file(state, str(temporary))
        digest = file_sha256(temporary)
    meta = {"config": dataclasses.asdict(detector.config), "sha256": digest, **(card or {})}
    write_json_atomic(directory / CONFIG, meta)
    return directory / WEIGHTS


def load(path: str | os.PathLike) -> tuple[KeypointDetector, dict[str, Any]]:
    """A detector (in eval mode) from a directory or its ``detector.safetensors``, and its card."""
    path = Path(path)
    if not path.exists():
        raise WeightsError(f"{path}: no such detector (expected a folder with {WEIGHTS} and {CONFIG})")
    directory = path if path.is_dir() else path.parent
    weights, config = directory / WEIGHTS, directory / CONFIG
    if not weights.is_file() or not config.is_file():
        raise WeightsError(f"{directory}: expected {WEIGHTS} and {CONFIG} there")  # a folder without them
    try:
        meta = json.loads(config.read_text())
        detector = KeypointDetector(DetectorConfig(**meta["config"]))
        detector.load_state_dict(load_file(str(weights)))
    except (ValueError, KeyError, TypeError, RuntimeError, OSError) as error:
        raise WeightsError(f"{weights}: not weights for its {CONFIG} ({str(error).splitlines()[0]})") from None
    return detector.eval(), meta


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """A training checkpoint, read with ``weights_only=True``: a file that holds code is refused."""
    return load_torch_state(path, WeightsError)
