"""Training job of the FVD-lite video encoder (:mod:`gem4d_lite.models.video_encoder`)."""

from __future__ import annotations

import torch
from torch import nn

from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.data.labels import clip_labels
from gem4d_lite.models.video_encoder import VideoEncoder, VideoEncoderConfig
from gem4d_lite.train.jobs import random_indices


class _ClassificationLoss(nn.Module):
    def __init__(self, encoder: VideoEncoder) -> None:
        super().__init__()
        self.encoder = encoder

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        logits = self.encoder(batch["clips"])
        loss = nn.functional.cross_entropy(logits, batch["labels"])
        accuracy = (logits.argmax(-1) == batch["labels"]).float().mean()
        return loss, {"cross_entropy": loss.item(), "accuracy": accuracy.item()}


class VideoEncoderJob:
    """Clips -> a classifier of (task, named color); its penultimate features grade FVD-lite."""

    kind = "video_encoder"

    def __init__(self, clips: Clips, config: VideoEncoderConfig | None = None) -> None:
        self.settings = config or VideoEncoderConfig()
        self.rgb = clips.rgb
        self.labels = torch.from_numpy(clip_labels(clips.tasks, clips.instructions))
        self.encoder = self.settings.build()
        self.module = _ClassificationLoss(self.encoder)

    def batch(self, generator: torch.Generator, batch_size: int, device: torch.device) -> dict:
        index = random_indices(generator, len(self.rgb), batch_size)
        return {"clips": to_model_images(self.rgb[index.numpy()]).to(device), "labels": self.labels[index].to(device)}

    def config(self) -> dict:
        return {"widths": list(self.settings.widths), "hidden": self.settings.hidden,
                "feature_dim": self.settings.feature_dim}

    def export(self, module: nn.Module) -> dict[str, torch.Tensor]:
        return module.encoder.state_dict()
