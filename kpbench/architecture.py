"""A keypoint detector's architecture as plain data (no torch, no NumPy): what its weights file
needs to be read, and what the training options and the card name. Outside kpbench.observations,
so that declaring the training options (``kpbench detector train --help``) imports no provider."""

from __future__ import annotations

import dataclasses

from kpbench.errors import InvalidArgumentError

ARCHS = ("lean", "vgg")


@dataclasses.dataclass(frozen=True)
class DetectorConfig:
    """A detector's architecture: K keypoints, its encoder, whether its decoder also sees another
    frame, the width of the Gaussian maps it redraws them as, and the frames it reads."""

    keypoints: int = 10
    arch: str = "lean"
    conditional: bool = False
    sigma: float = 0.12  # Gaussian width, in [-1, 1] image units (about 8 pixels at 128x128)
    decoder_channels: int = 32
    frame_size: int = 128  # the square RGB frames it reads: the tasks' render width and height

    def __post_init__(self) -> None:
        if self.arch not in ARCHS:
            raise InvalidArgumentError(f"arch {self.arch!r} is not one of {ARCHS}")
        if self.keypoints < 1 or self.sigma <= 0 or self.frame_size < 32:
            raise InvalidArgumentError("keypoints must be >= 1, sigma > 0 and frame_size >= 32")

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """(height, width, 3): the uint8 frames the detector reads."""
        return (self.frame_size, self.frame_size, 3)
