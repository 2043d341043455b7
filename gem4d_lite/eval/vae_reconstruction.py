"""The VAE's reconstructions of frames and their PSNR (notebook 02; the figure is ``viz.dual_flow_panel``)."""

from __future__ import annotations

import numpy as np
import torch

from gem4d_lite.data.images import to_model_images, to_uint8_images
from gem4d_lite.metrics.video import psnr


@torch.no_grad()
def vae_reconstructions(vae, frames: np.ndarray, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """VAE reconstructions of uint8 frames (N, H, W, 3) and their PSNR in dB (N,), uint8 range.

    The posterior mean is decoded (what the world model's latents are made of).
    """
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 (N, H, W, 3), got {frames.dtype} {frames.shape}")
    vae.eval()
    recon = np.concatenate([to_uint8_images(vae.decode(vae.encode(to_model_images(frames[i:i + batch]))))
                            for i in range(0, len(frames), batch)])
    values = np.array([psnr(r.astype(np.float64), f.astype(np.float64), data_range=255.0)
                       for r, f in zip(recon, frames)])
    return recon, values
