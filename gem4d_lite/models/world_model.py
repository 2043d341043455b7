"""The world model at inference: the video DiT + the VAE, and nothing else.

:func:`rollout` generates the future frames of a clip from I_0 and an instruction by
integrating the video DiT's velocity from noise (t = 1) to data (t = 0) in latent space and
decoding every frame with the VAE. It receives the video DiT alone, so the geometry branch
(paper section 3.3) cannot run at inference: the zero-inference-cost property holds by
construction, and tests check that samples are bit-identical with the branch deleted.
"""

from __future__ import annotations

import torch

from gem4d_lite.flow.samplers import sample
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.video_dit import VideoDiT


def rollout_noise(seeds: list[int], video: VideoDiT) -> torch.Tensor:
    """Starting noise (B, F, C, h, w), one torch.Generator per seed, so that a clip's noise does
    not depend on its batch neighbours (paired comparisons across models and batch sizes)."""
    shape = (video.num_frames, video.latent_channels, video.height, video.width)
    return torch.stack([torch.randn(shape, generator=torch.Generator().manual_seed(int(s))) for s in seeds])


@torch.no_grad()
def rollout(video: VideoDiT, vae: TinyVAE, first_images: torch.Tensor, instruction_ids: torch.Tensor,
            noise: torch.Tensor, steps: int = 20, method: str = "heun") -> torch.Tensor:
    """Generate future frames.

    Args:
        video: the video DiT; vae: the VAE whose latents it was trained on.
        first_images: (B, 3, H, W) I_0 in [-1, 1].
        instruction_ids: (B, L) token ids.
        noise: (B, F, C, h, w) starting noise (see :func:`rollout_noise`).
        steps, method: ODE solver settings (:func:`gem4d_lite.flow.samplers.sample`).

    Returns:
        (B, F, 3, H, W) generated frames in [-1, 1] (the F frames after I_0).
    """
    was_training = video.training
    video.eval()
    first_latent = vae.encode(first_images)
    x = sample(lambda x_t, t: video(x_t, t, first_latent, instruction_ids), noise, steps, method)
    latents = video.from_flow_space(x, first_latent)
    b, f = latents.shape[:2]
    frames = vae.decode(latents.flatten(0, 1)).unflatten(0, (b, f))
    video.train(was_training)
    return frames
