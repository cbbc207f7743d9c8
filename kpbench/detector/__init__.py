"""Training, evaluating, picturing and benchmarking the unsupervised keypoint detector.

The network itself, its weights files and its inference live with the learned-kp observation in
``kpbench.observations`` (``network``, ``weights``, ``onnx_detector``): the env needs them, and
nothing in the env's import path reaches up into this package. Importing it imports torch.
"""

from kpbench.observations.network import DetectorConfig, KeypointDetector

__all__ = ["DetectorConfig", "KeypointDetector"]
