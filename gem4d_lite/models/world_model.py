"""The world model at inference: the video DiT + the VAE, and nothing else.

:func:`rollout` generates the future frames of a clip from I_0 and an instruction by
integrating the video DiT's velocity from noise (t = 1) to data (t = 0) in latent space and
decoding every frame with the VAE. It receives the video DiT alone, so the geometry branch
(paper section 3.3) cannot run at inference: the zero-inference-cost property holds by
construction, and tests check that samples are bit-identical with the branch deleted.

Classifier-free guidance on the instruction (:class:`Guidance`, off by default): a model trained
with ``instruction_dropout`` also knows the null instruction (padding ids only), and sampling can
extrapolate from it, ``v = v_null + w (v_instr - v_null)``, on the times ``t_low <= t <= t_high``
(``w = 1`` is the conditional model alone). It costs a second velocity evaluation wherever it is on.

A video DiT with depth channels (the ``tesseract`` baseline) is conditioned on the first frame's
depth too: pass ``first_depth`` (meters) to :func:`rollout`; :func:`rollout_4d` also returns its
generated depth in meters at the image resolution (what it offers AIDS in place of an estimator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from gem4d_lite.data.tokenizer import PAD_ID
from gem4d_lite.flow.samplers import sample
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.video_dit import VideoDiT


@dataclass(frozen=True)
class Guidance:
    """Classifier-free guidance: scale w (1 = off) on the flow times t_low <= t <= t_high."""

    scale: float = 1.0
    t_low: float = 0.0
    t_high: float = 1.0

    def __post_init__(self) -> None:
        if not (self.scale >= 0 and 0 <= self.t_low <= self.t_high <= 1):
            raise ValueError(f"guidance needs scale >= 0 and 0 <= t_low <= t_high <= 1, got {self}")

    def active(self, t: float) -> bool:
        return self.scale != 1.0 and self.t_low <= t <= self.t_high


SHIPPED_GUIDANCE = 5.0  # the scale w at which the shipped world models are sampled and graded (chosen on validation)


def check_guidance_scale(scale: float) -> None:
    """ValueError unless ``scale`` is a guidance scale w: a finite number >= 0 (1: off)."""
    if not (math.isfinite(scale) and scale >= 0):
        raise ValueError(f"guidance must be a finite number >= 0 (1: off), got {scale}")


def sampling_guidance(config, scale: float) -> Guidance | None:
    """The guidance of scale ``scale`` (None at 1: off) for a world model of ``config`` (a WorldModelConfig);
    ValueError for a model trained without instruction dropout, which never saw the null instruction."""
    if scale == 1.0:
        return None
    if not config.instruction_dropout > 0:
        raise ValueError(f"guidance w = {scale} needs a world model trained with instruction dropout (the null "
                         "instruction it extrapolates from); this one was trained without")
    return Guidance(scale)


def guided_velocity(video: VideoDiT, first_latent: torch.Tensor, instruction_ids: torch.Tensor,
                    guidance: Guidance | None = None):
    """The velocity function (x_t (B, F, C + D, h, w), t (B,)) -> (B, F, C + D, h, w) that the sampler integrates.

    Where guidance is active the conditional and the null pass run as one batch of 2B.
    """
    null_ids = torch.full_like(instruction_ids, PAD_ID)

    def velocity(x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        if guidance is None or not guidance.active(float(t[0])):
            return video(x_t, t, first_latent, instruction_ids)
        both = video(torch.cat([x_t, x_t]), torch.cat([t, t]), torch.cat([first_latent, first_latent]),
                     torch.cat([instruction_ids, null_ids]))
        conditional, null = both.chunk(2)
        return null + guidance.scale * (conditional - null)

    return velocity


def rollout_noise(seeds: list[int], video: VideoDiT) -> torch.Tensor:
    """Starting noise (B, F, C + D, h, w), one torch.Generator per seed, so that a clip's noise does
    not depend on its batch neighbours (paired comparisons across models and batch sizes).

    The C latent channels are drawn first, so they are the same for every model whatever its depth
    channels D (drawn after them from the same generator)."""
    def one(seed: int) -> torch.Tensor:
        generator = torch.Generator().manual_seed(int(seed))
        noise = torch.randn((video.num_frames, video.latent_channels, video.height, video.width), generator=generator)
        if not video.depth_channels:
            return noise
        depth = torch.randn((video.num_frames, video.depth_channels, video.height, video.width), generator=generator)
        return torch.cat([noise, depth], dim=1)

    return torch.stack([one(s) for s in seeds])


def first_condition(video: VideoDiT, vae: TinyVAE, first_images: torch.Tensor,
                    first_depth: torch.Tensor | None = None) -> torch.Tensor:
    """The video DiT's ``first_latent`` (B, C + D, h, w): I_0's VAE latent, and for a model with
    depth channels the depth latent of ``first_depth`` (B, H, W) meters."""
    first_latent = vae.encode(first_images)
    if not video.depth_channels:
        return first_latent
    if first_depth is None:
        raise ValueError("this world model has depth channels and is conditioned on the first frame's depth: "
                         "pass first_depth (B, H, W) in meters")
    if tuple(first_depth.shape) != (first_images.shape[0], *first_images.shape[2:]):
        raise ValueError(f"first_depth must have shape {(first_images.shape[0], *first_images.shape[2:])}, "
                         f"got {tuple(first_depth.shape)}")
    return torch.cat([first_latent, video.depth_latent(first_depth)], dim=1)


@torch.no_grad()
def rollout(video: VideoDiT, vae: TinyVAE, first_images: torch.Tensor, instruction_ids: torch.Tensor,
            noise: torch.Tensor, steps: int = 20, method: str = "heun",
            guidance: Guidance | None = None, first_depth: torch.Tensor | None = None) -> torch.Tensor:
    """Generate future frames.

    Args:
        video: the video DiT; vae: the VAE whose latents it was trained on.
        first_images: (B, 3, H, W) I_0 in [-1, 1].
        instruction_ids: (B, L) token ids.
        noise: (B, F, C + D, h, w) starting noise (see :func:`rollout_noise`).
        steps, method: ODE solver settings (:func:`gem4d_lite.flow.samplers.sample`).
        guidance: classifier-free guidance on the instruction (default: none).
        first_depth: (B, H, W) meters, I_0's depth; required by (and only used by) a video DiT
            with depth channels.

    Returns:
        (B, F, 3, H, W) generated frames in [-1, 1] (the F frames after I_0).
    """
    return _generate(video, vae, first_images, instruction_ids, noise, steps, method, guidance, first_depth)[0]


@torch.no_grad()
def rollout_4d(video: VideoDiT, vae: TinyVAE, first_images: torch.Tensor, first_depth: torch.Tensor,
               instruction_ids: torch.Tensor, noise: torch.Tensor, steps: int = 20, method: str = "heun",
               guidance: Guidance | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`rollout` of a video DiT with depth channels, with its generated depth:
    (frames (B, F, 3, H, W) in [-1, 1], depth (B, F, H, W) meters at the image resolution)."""
    if not video.depth_channels:
        raise ValueError("rollout_4d needs a video DiT with depth channels (the tesseract variant)")
    return _generate(video, vae, first_images, instruction_ids, noise, steps, method, guidance, first_depth)


def _generate(video, vae, first_images, instruction_ids, noise, steps, method, guidance, first_depth):
    """(frames (B, F, 3, H, W), depth (B, F, H, W) meters or None without depth channels)."""
    was_training = video.training
    video.eval()
    first_latent = first_condition(video, vae, first_images, first_depth)
    x = sample(guided_velocity(video, first_latent, instruction_ids, guidance), noise, steps, method)
    latents = video.from_flow_space(x, first_latent)
    depth = None
    if video.depth_channels:
        latents, depth_latents = video.split_channels(latents)
        depth = video.depth_meters(depth_latents, tuple(first_images.shape[2:]))
    b, f = latents.shape[:2]
    frames = vae.decode(latents.flatten(0, 1)).unflatten(0, (b, f))
    video.train(was_training)
    return frames, depth
