"""Tiny per-frame VAE: 64x64x3 RGB in [-1, 1] <-> a 16x16x4 latent (the lite stand-in for
the video backbones' 3D VAE; docs/design.md §2 and §9).

Encoder: conv -> [ResBlock, stride-2 conv] x 2 -> ResBlock -> (mean, log-variance), so the
latent is 4x smaller per side. Decoder: the mirror image with nearest-neighbour upsampling.
GroupNorm + SiLU throughout, as in the LDM autoencoder, at a laptop size (~0.3 M params).

The KL term keeps the posterior close to N(0, I) so that the latent has no arbitrary scale;
the world model still standardizes latents with per-channel statistics measured on the
training frames (``latent_mean`` / ``latent_std`` buffers, set by :meth:`set_latent_stats`)
so its flow path starts from unit-variance data, as Stable Diffusion's ``scale_factor`` does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from gem4d_lite.data.images import to_model_images


def _norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(min(8, channels), channels)


class ResBlock(nn.Module):
    """GroupNorm -> SiLU -> conv3x3, twice, plus a (1x1-projected) skip connection."""

    def __init__(self, in_channels: int, out_channels: int | None = None) -> None:
        super().__init__()
        out_channels = out_channels or in_channels
        self.body = nn.Sequential(
            _norm(in_channels), nn.SiLU(), nn.Conv2d(in_channels, out_channels, 3, padding=1),
            _norm(out_channels), nn.SiLU(), nn.Conv2d(out_channels, out_channels, 3, padding=1),
        )
        self.skip = nn.Identity() if in_channels == out_channels else nn.Conv2d(in_channels, out_channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.skip(x) + self.body(x)


class TinyVAE(nn.Module):
    """Per-frame KL autoencoder.

    Args:
        latent_channels: C of the latent.
        widths: channels at full, 1/2 and 1/4 resolution.
    """

    def __init__(self, latent_channels: int = 4, widths: tuple[int, int, int] = (16, 32, 64)) -> None:
        super().__init__()
        w0, w1, w2 = widths
        self.latent_channels = latent_channels
        self.downsample = 4
        self.encoder = nn.Sequential(
            nn.Conv2d(3, w0, 3, padding=1), ResBlock(w0), nn.Conv2d(w0, w1, 3, stride=2, padding=1),
            ResBlock(w1), nn.Conv2d(w1, w2, 3, stride=2, padding=1), ResBlock(w2),
            _norm(w2), nn.SiLU(), nn.Conv2d(w2, 2 * latent_channels, 3, padding=1),
        )
        self.decoder = nn.Sequential(
            nn.Conv2d(latent_channels, w2, 3, padding=1), ResBlock(w2),
            nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv2d(w2, w1, 3, padding=1), ResBlock(w1),
            nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv2d(w1, w0, 3, padding=1), ResBlock(w0),
            _norm(w0), nn.SiLU(), nn.Conv2d(w0, 3, 3, padding=1),
        )
        self.register_buffer("latent_mean", torch.zeros(latent_channels))
        self.register_buffer("latent_std", torch.ones(latent_channels))

    @staticmethod
    def _check_images(images: torch.Tensor) -> None:
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"images must have shape (B, 3, H, W), got {tuple(images.shape)}")
        if images.shape[-1] % 4 or images.shape[-2] % 4:
            raise ValueError(f"image height and width must be divisible by 4, got {tuple(images.shape[-2:])}")

    def encode_distribution(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """images (B, 3, H, W) in [-1, 1] -> posterior (mean, logvar), each (B, C, H/4, W/4)."""
        self._check_images(images)
        mean, logvar = self.encoder(images).chunk(2, dim=1)
        return mean, logvar.clamp(-30.0, 20.0)

    def decode_raw(self, z: torch.Tensor) -> torch.Tensor:
        """Raw (unstandardized) latents (B, C, h, w) -> images (B, 3, 4h, 4w), not clamped."""
        return self.decoder(z)

    def forward(self, images: torch.Tensor, noise: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Training pass: (reconstruction, posterior mean, posterior logvar) with a sampled latent.

        noise: (B, C, H/4, W/4) standard normal draws for the reparameterization (None: fresh).
        """
        mean, logvar = self.encode_distribution(images)
        if noise is None:
            noise = torch.randn_like(mean)
        z = mean + torch.exp(0.5 * logvar) * noise
        return self.decode_raw(z), mean, logvar

    # ------------------------------------------------------------------ world-model interface
    def _stats(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.latent_mean.view(1, -1, 1, 1), self.latent_std.view(1, -1, 1, 1)

    @torch.no_grad()
    def set_latent_stats(self, latents: torch.Tensor) -> None:
        """Set per-channel mean/std from raw posterior means (N, C, h, w) of training frames."""
        self.latent_mean.copy_(latents.mean(dim=(0, 2, 3)))
        self.latent_std.copy_(latents.std(dim=(0, 2, 3)).clamp_min(1e-6))

    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """images (B, 3, H, W) in [-1, 1] -> STANDARDIZED posterior means (B, C, H/4, W/4)."""
        mean, _ = self.encode_distribution(images)
        shift, scale = self._stats()
        return (mean - shift) / scale

    def decode(self, latents: torch.Tensor) -> torch.Tensor:
        """STANDARDIZED latents (B, C, h, w) -> images (B, 3, 4h, 4w) clamped to [-1, 1]."""
        shift, scale = self._stats()
        return self.decode_raw(latents * scale + shift).clamp(-1.0, 1.0)


def vae_loss(images: torch.Tensor, reconstruction: torch.Tensor, mean: torch.Tensor, logvar: torch.Tensor,
             kl_weight: float) -> tuple[torch.Tensor, dict[str, float]]:
    """Mean squared + mean absolute reconstruction error + ``kl_weight`` x mean KL(q || N(0, I)).

    Returns (loss, logs) with logs ``{"mse", "l1", "kl"}`` (per element means).
    """
    mse = F.mse_loss(reconstruction, images)
    l1 = (reconstruction - images).abs().mean()
    kl = 0.5 * (mean.pow(2) + logvar.exp() - 1.0 - logvar).mean()
    return mse + l1 + kl_weight * kl, {"mse": mse.item(), "l1": l1.item(), "kl": kl.item()}


@dataclass
class VAEConfig:
    """latent_channels, widths: the architecture; kl_weight: weight of the mean KL term."""

    latent_channels: int = 4
    widths: tuple[int, int, int] = (16, 32, 64)
    kl_weight: float = 1e-4

    def build(self) -> TinyVAE:
        return TinyVAE(latent_channels=self.latent_channels, widths=tuple(self.widths))


@torch.no_grad()
def encode_clips(vae: TinyVAE, rgb: np.ndarray, batch: int = 256) -> torch.Tensor:
    """Standardized VAE latents of clips: uint8 (N, F, H, W, 3) -> (N, F, C, h, w)."""
    n, f = rgb.shape[:2]
    frames = rgb.reshape(n * f, *rgb.shape[2:])
    latents = torch.cat([vae.encode(to_model_images(frames[i : i + batch])) for i in range(0, len(frames), batch)])
    return latents.view(n, f, *latents.shape[1:])
