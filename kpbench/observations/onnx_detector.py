"""Detector inference for the learned-kp observation: the trained weights, run by onnxruntime.

At batch 1 (one frame per env step) PyTorch's per-operator overhead costs as much as the
convolutions themselves; onnxruntime runs the same graph about 1.5x faster there and equally fast on
batches. The graph is exported in memory from the safetensors weights that the task version pins,
so there is still one weights file, one hash, and outputs equal to PyTorch's to float rounding.
"""

from __future__ import annotations

import io
import warnings

import numpy as np

from kpbench.errors import InvalidArgumentError
from kpbench.observations.network import KeypointDetector


class OnnxDetector:
    """``detector(frames)`` -> keypoints (B, K, 2) in [-1, 1] and confidence (B, K), as float32
    numpy arrays, for uint8 frames (B, H, W, 3) of the detector's ``config.frame_shape``. One
    intra-op thread: vector envs run one detector per core already, and a second thread only slows
    batch-1 inference."""

    def __init__(self, detector: KeypointDetector, threads: int = 1) -> None:
        import onnxruntime
        import torch

        self.config = detector.config
        self.frame_shape = detector.config.frame_shape
        graph = io.BytesIO()
        example = torch.zeros((1, *self.frame_shape), dtype=torch.uint8)
        with warnings.catch_warnings():  # the TorchScript exporter announces its own deprecation
            warnings.simplefilter("ignore")
            torch.onnx.export(
                detector.eval(),
                (example,),
                graph,
                input_names=["frames"],
                output_names=["keypoints", "confidence"],
                dynamic_axes={"frames": {0: "batch"}},
                opset_version=17,
                dynamo=False,
            )
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        self.session = onnxruntime.InferenceSession(graph.getvalue(), options, providers=["CPUExecutionProvider"])

    def __call__(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints (B, K, 2) and confidences (B, K) of uint8 ``frames`` (B, H, W, 3)."""
        if frames.dtype != np.uint8 or frames.shape[1:] != self.frame_shape:
            expected = ", ".join(map(str, self.frame_shape))
            raise InvalidArgumentError(f"expected uint8 frames (B, {expected}), got {frames.dtype} {frames.shape}")
        keypoints, confidence = self.session.run(None, {"frames": np.ascontiguousarray(frames)})
        return keypoints, confidence
