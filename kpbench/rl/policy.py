"""Writing trained policies as ONNX files: the actor's observation normalizer and MLP, deterministic
actions, and the task they were trained on in the file's metadata. They run with onnxruntime
alone (``kpbench.evaluation.OnnxPolicy``, re-exported here), so evaluating a policy never
unpickles anything and needs no torch."""

from __future__ import annotations

import inspect
import json
import os
import warnings
from pathlib import Path
from typing import Any

from kpbench.evaluation.policy import OnnxPolicy, PolicyError
from kpbench.fileio import atomic_path

__all__ = ["OPSET", "OnnxPolicy", "PolicyError", "export_onnx", "exportable_actor"]

OPSET = 18


def exportable_actor(actor):
    """rsl-rl's own ONNX-ready copy of ``actor`` (normalizer, MLP, deterministic head), across the
    releases kpbench supports: 5.5.0-5.5.1 take ``as_onnx(verbose)``, 5.5.2 and 6.x ``as_onnx()``."""
    if "verbose" in inspect.signature(actor.as_onnx).parameters:
        return actor.as_onnx(verbose=False)
    return actor.as_onnx()


def export_onnx(
    actor, path: str | os.PathLike, metadata: dict[str, Any], frames: tuple[tuple[int, ...], int] | None = None
) -> Path:
    """Writes ``actor`` (an rsl-rl ``MLPModel``, or a ``CNNModel`` on frames) as ONNX: input
    ``obs`` (B, D), output ``actions`` (B, A); ``metadata`` (task spec, training run) goes into the
    file as JSON. ``frames``: (the env's frame shape, the downsampling factor) of a ``CNNModel``,
    whose file then takes flattened frames and prepares them itself (``kpbench.rl.pixels``)."""
    import onnx
    import torch

    model = exportable_actor(actor).to("cpu").eval()
    if hasattr(actor, "cnns"):
        from kpbench.rl.pixels import FramePolicy

        if frames is None:
            raise PolicyError("a convolutional actor needs the frame shape and downsampling to be exported")
        model = FramePolicy(model, frames[0], frames[1]).eval()
    path = Path(path)
    with atomic_path(path) as temporary, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter announces its own deprecation
        torch.onnx.export(
            model,
            model.get_dummy_inputs(),
            str(temporary),
            input_names=["obs"],
            output_names=["actions"],
            dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
            opset_version=OPSET,
            dynamo=False,
        )
        graph = onnx.load(str(temporary))
        entry = graph.metadata_props.add()
        entry.key, entry.value = "kpbench", json.dumps(metadata)
        onnx.save(graph, str(temporary))
    return path
