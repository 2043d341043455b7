"""The evaluation depth estimator (the Depth Anything stand-in, docs/design.md §2 Lite substitutes).

A small monocular U-Net, deliberately unlike the geometry teacher (convolutions, one frame
at a time, no temporal context) and trained separately, so that grading generated frames
with it does not grade a world model with its own distillation teacher. Input one RGB frame
(B, 3, H, W) in [-1, 1]; output metric z-depth (B, H, W) in meters (exp of a log-depth map).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


def _conv(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, 3, padding=1), nn.BatchNorm2d(out_channels), nn.ReLU(),
                         nn.Conv2d(out_channels, out_channels, 3, padding=1), nn.BatchNorm2d(out_channels), nn.ReLU())


class DepthEstimator(nn.Module):
    """U-Net with ``len(widths)`` resolutions, max-pool down, bilinear up, skip concatenation."""

    def __init__(self, widths: tuple[int, ...] = (16, 32, 64, 96)) -> None:
        super().__init__()
        self.widths = tuple(widths)
        self.down = nn.ModuleList()
        previous = 3
        for width in widths:
            self.down.append(_conv(previous, width))
            previous = width
        self.up = nn.ModuleList(_conv(widths[i + 1] + widths[i], widths[i]) for i in reversed(range(len(widths) - 1)))
        self.head = nn.Conv2d(widths[0], 1, 1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """images (B, 3, H, W) in [-1, 1] -> log depth (B, H, W); H, W divisible by 2^(levels-1)."""
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"images must have shape (B, 3, H, W), got {tuple(images.shape)}")
        skips = []
        x = images
        for index, block in enumerate(self.down):
            x = block(x if index == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        for block, skip in zip(self.up, reversed(skips[:-1])):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = block(torch.cat([x, skip], dim=1))
        return self.head(x)[:, 0]

    @torch.no_grad()
    def predict(self, images: torch.Tensor) -> torch.Tensor:
        """Metric depth (B, H, W) in meters, in eval mode."""
        was_training = self.training
        self.eval()
        depth = self(images).exp()
        self.train(was_training)
        return depth


@dataclass
class DepthEstimatorConfig:
    """Architecture of :class:`DepthEstimator`."""

    widths: tuple[int, ...] = (16, 32, 64, 96)

    def build(self) -> DepthEstimator:
        return DepthEstimator(widths=tuple(self.widths))
