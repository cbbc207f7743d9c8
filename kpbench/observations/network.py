"""The unsupervised keypoint detector (after Jakab et al. 2018, as in the study's section 5.1).

encoder: frame (B, 3, 128, 128) -> K heatmaps (B, K, 16, 16) (lean) or (B, K, 32, 32) (vgg)
    (128 = ``DetectorConfig.frame_size``, the shipped detectors' frames)
spatial softmax: each heatmap -> a distribution over its cells; keypoint k = its expected (x, y),
    in [-1, 1] image coordinates; confidence k = the mass within one cell of its peak
Gaussian maps: each keypoint redrawn as exp(-|p - u_k|^2 / 2 sigma^2) on a 32x32 grid
decoder: Gaussian maps (+ appearance features of another frame, if conditional) -> frame

Both halves need to see a whole limb at once. A heatmap cell must tell the front foot from the
back foot, which look alike up close, and the decoder must draw a walker's 0.5 m shin between two
keypoints about 40 pixels apart. Hence dilated convolutions at 16x16 in both: the lean encoder
sees 137 pixels around each cell (a 4-layer encoder that saw 21 stalled at the PCA control).
The decoder reconstructs the frame at 64x64 (``RECONSTRUCTION``; a sub-pixel convolution from
32x32), compared with the frame averaged down to that size: a limb is still 3 pixels wide there,
and a full-resolution decoder made training 3x slower.
"""

from __future__ import annotations

import torch
from torch import nn

from kpbench.architecture import ARCHS as ARCHS  # re-exported with the model
from kpbench.architecture import DetectorConfig

HEATMAP = 32  # heatmap and Gaussian-map resolution
RECONSTRUCTION = 64  # the decoder's output resolution


def _conv(c_in: int, c_out: int, kernel: int = 3, stride: int = 1, dilation: int = 1) -> list[nn.Module]:
    padding = dilation * (kernel // 2)
    return [nn.Conv2d(c_in, c_out, kernel, stride, padding, dilation), nn.ReLU(inplace=True)]


def _encoder(arch: str) -> tuple[nn.Sequential, int]:
    """Frame -> heatmap features (16x16 lean, 32x32 vgg); returns the module and its channels."""
    if arch == "lean":  # strided early layers keep CPU inference near 1,000 frames/s
        layers = _conv(3, 16, 5, 2) + _conv(16, 32, 3, 2) + _conv(32, 32) + _conv(32, 64, 3, 2) + _conv(64, 64)
        layers += _conv(64, 64, dilation=2) + _conv(64, 64, dilation=4)
        return nn.Sequential(*layers), 64
    # VGG16-style: 3x3 convolutions in pairs, doubling channels after each 2x2 max-pool
    layers = _conv(3, 64) + _conv(64, 64) + [nn.MaxPool2d(2)]
    layers += _conv(64, 128) + _conv(128, 128) + [nn.MaxPool2d(2)]
    layers += _conv(128, 256) + _conv(256, 256) + _conv(256, 256)
    return nn.Sequential(*layers), 256


def spatial_softmax(heatmaps: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(B, K, H, W) logits -> keypoints (B, K, 2) as (x, y) in [-1, 1], confidence (B, K) in
    [0, 1] (probability mass in the 3x3 cells around the peak), and the distributions."""
    b, k, h, w = heatmaps.shape
    probabilities = torch.softmax(heatmaps.reshape(b, k, h * w), dim=-1).reshape(b, k, h, w)
    xs = torch.linspace(-1, 1, w, device=heatmaps.device, dtype=heatmaps.dtype)
    ys = torch.linspace(-1, 1, h, device=heatmaps.device, dtype=heatmaps.dtype)
    x = (probabilities.sum(dim=2) * xs).sum(dim=-1)
    y = (probabilities.sum(dim=3) * ys).sum(dim=-1)
    peak = (nn.functional.avg_pool2d(probabilities, 3, 1, 1, count_include_pad=False) * 9).amax(dim=(2, 3))
    return torch.stack([x, y], dim=-1), peak.clamp(0, 1), probabilities


def gaussian_maps(keypoints: torch.Tensor, sigma: float, size: int = HEATMAP) -> torch.Tensor:
    """(B, K, 2) keypoints in [-1, 1] -> (B, K, size, size) maps peaking at 1 on each keypoint."""
    grid = torch.linspace(-1, 1, size, device=keypoints.device, dtype=keypoints.dtype)
    dx = (grid[None, None, None, :] - keypoints[..., 0, None, None]) ** 2
    dy = (grid[None, None, :, None] - keypoints[..., 1, None, None]) ** 2
    return torch.exp(-(dx + dy) / (2 * sigma**2))


class _Decoder(nn.Module):
    """Gaussian maps (+ appearance) at 32x32 -> frame at 64x64: a dilated 16x16 stage for reach,
    the input maps again at 32x32 for precise positions, then a sub-pixel convolution."""

    def __init__(self, c_in: int, c: int) -> None:
        super().__init__()
        self.reach = nn.Sequential(*_conv(c_in, c, 3, 2), *_conv(c, c, dilation=2), *_conv(c, c, dilation=4))
        self.draw = nn.Sequential(*_conv(c + c_in, c), nn.Conv2d(c, 12, 3, 1, 1), nn.PixelShuffle(2))

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        reach = nn.functional.interpolate(self.reach(maps), scale_factor=2, mode="nearest")
        return self.draw(torch.cat([reach, maps], dim=1))


class KeypointDetector(nn.Module):
    """``forward(frames)`` -> keypoints (B, K, 2) in [-1, 1], confidence (B, K).
    ``reconstruct(frames, appearance_frames)`` -> the decoder's frames, for training."""

    def __init__(self, config: DetectorConfig | None = None) -> None:
        super().__init__()
        config = config or DetectorConfig()
        self.config = config
        features, channels = _encoder(config.arch)
        self.encoder = nn.Sequential(features, nn.Conv2d(channels, config.keypoints, 1))
        c = config.decoder_channels
        appearance = c if config.conditional else 0
        if config.conditional:  # Jakab's appearance path: another frame of the same episode
            self.appearance = nn.Sequential(*(_conv(3, 16, 5, 2) + _conv(16, c, 3, 2) + _conv(c, c)))
        self.decoder = _Decoder(config.keypoints + appearance, c)

    @staticmethod
    def prepare(frames: torch.Tensor) -> torch.Tensor:
        """uint8 (B, H, W, 3) -> float (B, 3, H, W) in [0, 1]; floats pass through."""
        if frames.dtype == torch.uint8:
            frames = frames.permute(0, 3, 1, 2).float() / 255
        return frames

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Keypoints (B, K, 2) in [-1, 1] and confidences (B, K) of ``frames``."""
        keypoints, confidence, _ = self.locate(frames)
        return keypoints, confidence

    def locate(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Keypoints, confidences and the heatmap distributions (B, K, H, W) they come from."""
        return spatial_softmax(self.encoder(self.prepare(frames)))

    @staticmethod
    def target(frames: torch.Tensor) -> torch.Tensor:
        """What ``reconstruct`` is compared with: the frame averaged down to 64x64."""
        return nn.functional.adaptive_avg_pool2d(KeypointDetector.prepare(frames), RECONSTRUCTION)

    def reconstruct(self, frames: torch.Tensor, appearance_frames: torch.Tensor | None = None) -> torch.Tensor:
        """The decoder's 64x64 frames redrawn from the keypoints it finds in ``frames``."""
        keypoints, _ = self(frames)
        return self.decode(keypoints, appearance_frames)

    def decode(self, keypoints: torch.Tensor, appearance_frames: torch.Tensor | None = None) -> torch.Tensor:
        """Keypoints (B, K, 2) (+ appearance frames) -> the reconstructed frames at 64x64."""
        maps = gaussian_maps(keypoints, self.config.sigma)
        if self.config.conditional:
            if appearance_frames is None:
                raise ValueError("a conditional detector reconstructs from appearance frames too")
            maps = torch.cat([maps, self.appearance(self.prepare(appearance_frames))], dim=1)
        return self.decoder(maps)
