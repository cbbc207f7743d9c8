"""Training, evaluating, picturing and benchmarking the unsupervised keypoint detector.

The network itself, its weights files and its inference live with the learned-kp observation in
``kpbench.observations`` (``network``, ``weights``, ``onnx_detector``): the env needs them, and
nothing in the env's import path reaches up into this package. ``DetectorConfig`` and
``KeypointDetector`` import torch on first access; importing the package (as ``kpbench detector
--help`` does, for ``kpbench.detector.cli``) does not.
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from kpbench.observations.network import DetectorConfig, KeypointDetector


def __getattr__(name: str) -> Any:
    if name in __all__:
        from kpbench.observations import network

        return getattr(network, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["DetectorConfig", "KeypointDetector"]
