"""Training job of the tiny VAE (:class:`gem4d_lite.models.vae.TinyVAE`) on single frames."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import torch
from torch import nn

from gem4d_lite.data.images import to_model_images
from gem4d_lite.models.vae import TinyVAE, VAEConfig, vae_loss
from gem4d_lite.train.jobs import random_indices


class _VAELoss(nn.Module):
    def __init__(self, vae: TinyVAE, kl_weight: float) -> None:
        super().__init__()
        self.vae, self.kl_weight = vae, kl_weight

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        reconstruction, mean, logvar = self.vae(batch["images"], batch["noise"])
        return vae_loss(batch["images"], reconstruction, mean, logvar, self.kl_weight)


class VAEJob:
    """Frames (N, H, W, 3) uint8 -> a trained TinyVAE with latent statistics set."""

    kind = "vae"

    def __init__(self, frames: np.ndarray, config: VAEConfig | None = None) -> None:
        self.settings = config or VAEConfig()
        self.frames = torch.from_numpy(np.ascontiguousarray(frames))
        self.vae = self.settings.build()
        self.module = _VAELoss(self.vae, self.settings.kl_weight)

    def batch(self, generator: torch.Generator, batch_size: int, device: torch.device) -> dict:
        index = random_indices(generator, len(self.frames), batch_size)
        images = to_model_images(self.frames[index])
        b, _, h, w = images.shape
        noise = torch.randn(b, self.settings.latent_channels, h // 4, w // 4, generator=generator)
        return {"images": images.to(device), "noise": noise.to(device)}

    def config(self) -> dict:
        return {**asdict(self.settings), "widths": list(self.settings.widths)}

    def export(self, module: nn.Module) -> dict[str, torch.Tensor]:
        vae = module.vae
        stride = max(1, len(self.frames) // 512)
        device = next(vae.parameters()).device
        with torch.no_grad():
            means = torch.cat([vae.encode_distribution(to_model_images(self.frames[i : i + 64 * stride : stride])
                                                       .to(device))[0]
                               for i in range(0, min(len(self.frames), 512 * stride), 64 * stride)])
        vae.set_latent_stats(means)
        return vae.state_dict()
