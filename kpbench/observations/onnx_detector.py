"""Detector inference for the learned-kp observation: the trained weights, run by onnxruntime.

At batch 1 (one frame per env step) PyTorch's per-operator overhead costs as much as the
convolutions themselves; onnxruntime runs the same graph about 1.5x faster there and equally fast on
batches. The graph is exported from the safetensors weights that the task version pins, once per
weights file (``kpbench.observations.graphs`` ships or caches it), so there is still one weights
file, one hash, and outputs equal to PyTorch's to float rounding. Only ``export_graph`` needs torch.
"""

from __future__ import annotations

import io
import warnings
from typing import TYPE_CHECKING

import numpy as np

from kpbench.errors import InvalidArgumentError

if TYPE_CHECKING:
    from kpbench.architecture import DetectorConfig
    from kpbench.observations.network import KeypointDetector

OPSET = 17


def export_graph(detector: KeypointDetector) -> bytes:
    """``detector`` as a serialized ONNX graph: uint8 ``frames`` (B, H, W, 3) -> ``keypoints``,
    ``confidence``. Deterministic: the same weights and torch give the same bytes."""
    import torch

    graph = io.BytesIO()
    example = torch.zeros((1, *detector.config.frame_shape), dtype=torch.uint8)
    with warnings.catch_warnings():  # the TorchScript exporter announces its own deprecation
        warnings.simplefilter("ignore")
        torch.onnx.export(
            detector.eval(),
            (example,),
            graph,
            input_names=["frames"],
            output_names=["keypoints", "confidence"],
            dynamic_axes={"frames": {0: "batch"}},
            opset_version=OPSET,
            dynamo=False,
        )
    return graph.getvalue()


class OnnxDetector:
    """``detector(frames)`` -> keypoints (B, K, 2) in [-1, 1] and confidence (B, K), as float32
    numpy arrays, for uint8 frames (B, H, W, 3) of the detector's ``config.frame_shape``. One
    intra-op thread: vector envs run one detector per core already, and a second thread only slows
    batch-1 inference. ``OnnxDetector(network)`` exports a torch network in memory;
    ``OnnxDetector.from_graph`` runs an exported graph without torch."""

    def __init__(self, detector: KeypointDetector, threads: int = 1) -> None:
        self._start(export_graph(detector), detector.config, threads)

    @classmethod
    def from_graph(cls, graph: bytes, config: DetectorConfig, threads: int = 1) -> OnnxDetector:
        """The detector of an exported graph (``export_graph``) whose architecture is ``config``."""
        detector = cls.__new__(cls)
        detector._start(graph, config, threads)
        return detector

    def _start(self, graph: bytes, config: DetectorConfig, threads: int) -> None:
        import onnxruntime

        self.config = config
        self.frame_shape = config.frame_shape
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        self.session = onnxruntime.InferenceSession(graph, options, providers=["CPUExecutionProvider"])

    def __call__(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints (B, K, 2) and confidences (B, K) of uint8 ``frames`` (B, H, W, 3)."""
        if frames.dtype != np.uint8 or frames.shape[1:] != self.frame_shape:
            expected = ", ".join(map(str, self.frame_shape))
            raise InvalidArgumentError(f"expected uint8 frames (B, {expected}), got {frames.dtype} {frames.shape}")
        keypoints, confidence = self.session.run(None, {"frames": np.ascontiguousarray(frames)})
        return keypoints, confidence
