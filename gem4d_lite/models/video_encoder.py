"""The FVD-lite feature extractor: a small video classifier of the toy world (the I3D stand-in).

FVD compares real and generated videos in the feature space of I3D, a video network trained to
recognise human actions. Its lite counterpart is trained on the world's own clips to recognise
what the clip shows: the task and the color of the object the instruction names (4 tasks x 4
colors = 16 classes, :func:`gem4d_lite.data.labels.clip_labels`). A clip in which the wrong block moves, or nothing
moves, looks different to it from a clip that does the task.

Architecture ((2+1)-D, as small video classifiers are): every frame, together with its change
from the first frame (so that motion is an explicit input), goes through a shared strided
2-D CNN; a temporal 1-D convolution mixes the frames; the mean over time is projected to
``feature_dim`` features (what FVD-lite uses) and a linear head gives the class logits.
Input: clips (B, F, 3, H, W) in [-1, 1], H and W divisible by 8.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from gem4d_lite.data.labels import NUM_CLASSES


def _down(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, 3, stride=2, padding=1),
                         nn.GroupNorm(4, out_channels), nn.SiLU())


class VideoEncoder(nn.Module):
    """clips (B, F, 3, H, W) -> features (B, feature_dim) and logits (B, NUM_CLASSES)."""

    def __init__(self, widths: tuple[int, ...] = (16, 32, 64), hidden: int = 128, feature_dim: int = 16,
                 num_classes: int = NUM_CLASSES) -> None:
        super().__init__()
        layers, previous = [], 6  # the frame and its change from frame 0
        for width in widths:
            layers.append(_down(previous, width))
            previous = width
        self.frame_net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(4), nn.Flatten(), nn.Linear(previous * 16, hidden),
                                       nn.SiLU())
        self.temporal = nn.Sequential(nn.Conv1d(hidden, hidden, 3, padding=1), nn.SiLU())
        self.project = nn.Linear(hidden, feature_dim)
        self.head = nn.Linear(feature_dim, num_classes)

    def features(self, clips: torch.Tensor) -> torch.Tensor:
        """(B, F, 3, H, W) in [-1, 1] -> (B, feature_dim): the FVD-lite features."""
        if clips.ndim != 5 or clips.shape[2] != 3:
            raise ValueError(f"clips must have shape (B, F, 3, H, W), got {tuple(clips.shape)}")
        b, f = clips.shape[:2]
        frames = torch.cat([clips, clips - clips[:, :1]], dim=2).flatten(0, 1)
        per_frame = self.frame_net(frames).unflatten(0, (b, f))  # (B, F, hidden)
        mixed = self.temporal(per_frame.transpose(1, 2)).mean(-1)  # (B, hidden)
        return self.project(mixed)

    def forward(self, clips: torch.Tensor) -> torch.Tensor:
        """(B, F, 3, H, W) -> class logits (B, NUM_CLASSES)."""
        return self.head(torch.nn.functional.silu(self.features(clips)))


@dataclass
class VideoEncoderConfig:
    """Architecture of :class:`VideoEncoder`."""

    widths: tuple[int, ...] = (16, 32, 64)
    hidden: int = 128
    feature_dim: int = 16

    def build(self) -> VideoEncoder:
        return VideoEncoder(widths=tuple(self.widths), hidden=self.hidden, feature_dim=self.feature_dim)
