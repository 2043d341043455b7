"""Training job of the world model: the joint objective ``L = L_vid + alpha * L_geo`` (paper Eq. 7).

Variants (one option, :data:`gem4d_lite.models.world_model_config.VARIANTS`):

- ``none``: alpha = 0, no geometry branch (the pixel-only baseline);
- ``dep``: the geometry latent g_0 is the patchified log-depth map (4 x 4 average-pooled
  per 16 x 16-pixel token: 16 channels), the paper's "Dep" ablation;
- ``static``: g_0 = tokens of the teacher trained on static twins (the VGGT stand-in);
- ``dynamic``: g_0 = tokens of the teacher trained on all tasks (full GEM-4D-lite);
- ``repa``: no geometry DiT; REPA's negative-cosine alignment of an MLP projection of m_t to
  the dynamic teacher's tokens (an extra baseline the paper does not have);
- ``gf``: Geometry Forcing in miniature (a baseline of the paper): as ``repa`` plus GF's "scale"
  term, a second head that regresses the unnormalized teacher tokens from the channel-normalized
  projection (:func:`gem4d_lite.flow.losses.geometry_forcing_losses`; its release normalizes over the
  wrong axis, CIntellifusion/GeometryForcing issue #4: here it is the channels of each token);
- ``tesseract``: TesserAct in miniature (a baseline of the paper), an explicit 4D-supervised world
  model: the video DiT generates per-frame log depth as extra channels of the same tokens
  (:class:`VideoDiT`'s ``depth_subcells``), with the same flow loss, conditioned on I_0 AND on the
  first frame's depth. It is the only variant that sees first-frame depth (the paper's note: its
  "Dep" ablation receives only noise and learns depth through the flow alone). Depth only: TesserAct
  also generates surface normals, which the dataset does not store (the renderer's face normals never
  leave gem4d_lite/world).

``gf`` and ``repa`` have no geometry DiT and nothing of theirs runs at inference; ``tesseract`` has no
geometry branch either, its depth is part of the video DiT (and of its samples).

Targets g_0 come from FROZEN models, so they are computed once for every training clip
(:func:`geometry_targets`) and standardized per channel. Each batch carries all of its
randomness (times, noise, mask scores, which clips are shown mirrored), so the loss is a pure function of the
batch. With ``mirror`` (``none`` only) the frames of the clips are also encoded mirrored left to right, and each
batch sample is drawn mirrored with probability 1/2: a mirrored tabletop world, whose instructions name no side.
The geometry flow uses the same t as the video flow (the paper writes both losses at one t).
The gradient of L_geo reaches the video DiT only through m_t (the geometry DiT's only scene
input), which is paper Eq. 8 and is checked numerically in tests.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.data.tokenizer import PAD_ID
from gem4d_lite.data.vocabulary import MAX_WORDS
from gem4d_lite.flow.losses import flow_matching_loss, geometry_forcing_losses, negative_cosine_alignment
from gem4d_lite.flow.path import interpolate, sample_times
from gem4d_lite.models.geometry_dit import GeometryDiT
from gem4d_lite.models.teacher import GeometryTeacher
from gem4d_lite.models.vae import TinyVAE, encode_clips
from gem4d_lite.models.video_dit import VideoDiT, pooled_log_depth
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.jobs import random_indices


class JointObjective(nn.Module):
    """The video DiT and (while training) its geometry branch; forward(batch) -> (L, logs)."""

    def __init__(self, config: WorldModelConfig, geo_dim: int = 0) -> None:
        super().__init__()
        self.config = config
        self.video = config.build_video()
        self.geometry: GeometryDiT | None = None
        self.projector: nn.Module | None = None
        self.scale_head: nn.Module | None = None
        if config.uses_geometry_dit:
            self.geometry = GeometryDiT(geo_dim=geo_dim, hidden_in=config.hidden, hidden=config.geo_hidden,
                                        depth=config.geo_depth, heads=config.heads, num_tokens=self.video.num_tokens)
        elif config.variant in ("repa", "gf"):
            self.projector = nn.Sequential(nn.Linear(config.hidden, 2 * config.hidden), nn.SiLU(),
                                           nn.Linear(2 * config.hidden, 2 * config.hidden), nn.SiLU(),
                                           nn.Linear(2 * config.hidden, geo_dim))
        if config.variant == "gf":  # GF's light head: normalized projection -> unnormalized teacher tokens
            self.scale_head = nn.Sequential(nn.Linear(geo_dim, config.hidden), nn.SiLU(),
                                            nn.Linear(config.hidden, geo_dim))

    def video_loss(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """(L_vid, m_t) of a batch (``tesseract``: L_vid over the latent channels only)."""
        l_vid, _, m_t = self._flow_losses(batch)
        return l_vid, m_t

    def _video_pass(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        x_t = interpolate(batch["latents"], batch["noise"], batch["t"])
        return self.video(x_t, batch["t"], batch["first"], batch["ids"], return_mid=True)

    def _flow_losses(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        """(L_vid, the depth channels' flow loss or None, m_t): one pass of the video DiT."""
        velocity, m_t = self._video_pass(batch)
        weights = batch.get("weights")
        if weights is not None:
            weights = weights.expand_as(velocity)
        if not self.video.depth_channels:
            return flow_matching_loss(velocity, batch["latents"], batch["noise"], mask=weights), None, m_t
        split = self.video.split_channels
        parts = zip(split(velocity), split(batch["latents"]), split(batch["noise"]),
                    split(weights) if weights is not None else (None, None))
        l_vid, l_depth = (flow_matching_loss(v, x, n, mask=w) for v, x, n, w in parts)
        return l_vid, l_depth, m_t

    def geometry_loss(self, batch: dict, m_t: torch.Tensor, logs: dict | None = None) -> torch.Tensor:
        """L_geo given m_t: geometry flow matching (dep/static/dynamic), REPA alignment, or GF's
        angular + scale alignment (its two terms also go to ``logs`` as L_angular, L_scale)."""
        if self.scale_head is not None:
            angular, scale = geometry_forcing_losses(self.projector(m_t), batch["g0"], self.scale_head)
            if logs is not None:
                logs.update(L_angular=angular.item(), L_scale=scale.item())
            return angular + self.config.gf_scale_weight * scale
        if self.projector is not None:
            return negative_cosine_alignment(self.projector(m_t), batch["g0"])
        g_t = interpolate(batch["g0"], batch["g_noise"], batch["t"])
        g_t, mask = self.geometry.mask_tokens(g_t, self.config.mask_ratio, scores=batch["mask_scores"])
        velocity = self.geometry(g_t, batch["t"], m_t)
        return flow_matching_loss(velocity, batch["g0"], batch["g_noise"],
                                  mask=mask if self.config.loss_on_masked else None)

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        """L = L_vid + alpha * L_geo (``none``: L_vid). ``tesseract``: L_geo is the same flow loss on
        the depth channels (L_vid stays the latent channels', comparable with the other variants)."""
        l_vid, l_depth, m_t = self._flow_losses(batch)
        if self.config.variant == "none":
            return l_vid, {"L_vid": l_vid.item()}
        logs: dict = {}
        l_geo = l_depth if l_depth is not None else self.geometry_loss(batch, m_t, logs)
        return self.joint_loss(l_vid, l_geo), {"L_vid": l_vid.item(), "L_geo": l_geo.item(), **logs}

    def joint_loss(self, l_vid: torch.Tensor, l_geo: torch.Tensor) -> torch.Tensor:
        """L = L_vid + alpha * L_geo (paper Eq. 7): the one place the two losses are combined (training, the
        Eq. 8 analysis and notebook 02 all call it)."""
        return l_vid + self.config.alpha * l_geo


def depth_tokens(depth: np.ndarray, patch: int = 16, pool: int = 4) -> torch.Tensor:
    """The "Dep" geometry latent: log depth (N, F, H, W) -> (N, F * (H/patch) * (W/patch), pool*pool).

    Each token holds its patch's log depth average-pooled to pool x pool, in (row, column) order.
    """
    x = torch.from_numpy(np.asarray(depth, dtype=np.float32)).clamp_min(1e-3).log()
    n, f, h, w = x.shape
    x = F.adaptive_avg_pool2d(x.view(n * f, 1, h, w), (h // patch * pool, w // patch * pool))
    gh, gw = h // patch, w // patch
    x = x.view(n, f, gh, pool, gw, pool).permute(0, 1, 2, 4, 3, 5)
    return x.reshape(n, f * gh * gw, pool * pool)


@torch.no_grad()
def teacher_tokens(teacher: GeometryTeacher, rgb: np.ndarray, batch: int = 64) -> torch.Tensor:
    """g_0 of the generated frames: teacher tokens of frames 1..F-1, (N, (F-1) * n, hidden)."""
    teacher.eval()
    out = [teacher.features(to_model_images(rgb[i : i + batch]))[:, 1:].flatten(1, 2) for i in range(0, len(rgb), batch)]
    return torch.cat(out)


def object_weights(moved_objects: np.ndarray, latent_size: int, weight: float) -> torch.Tensor:
    """Per-latent-cell weights of L_vid: (N, F+1, H, W) bool -> (N, F, 1, h, w) float32, h = w = latent_size.

    ``1 + weight * c``, where c in [0, 1] is the fraction of the cell's pixels that show a moved
    object in frame f or in frame 0: the residual flow's target ``z_f - z_0`` changes at both
    places, where the block is and where it was. The manipulated block covers a few of the 256
    cells of a frame, so in the plain mean its motion is a sliver of the loss, next to the camera's
    orbit over the whole table.
    """
    mask = torch.from_numpy(np.asarray(moved_objects, dtype=bool))
    either = (mask[:, 1:] | mask[:, :1]).float()
    n, f, h, w = either.shape
    covered = F.adaptive_avg_pool2d(either.view(n * f, 1, h, w), latent_size)
    return (1.0 + weight * covered).view(n, f, 1, latent_size, latent_size)


def clip_weights(clips: Clips, config: WorldModelConfig) -> torch.Tensor | None:
    """The per-latent-cell weights of L_vid that ``config`` trains with (`object_weights` of the pixels its
    ``weight_parts`` names), (N, F, 1, h, w); None for the plain mean (object_weight 0)."""
    if config.object_weight <= 0:
        return None
    weighted = {"objects": clips.moved_objects, "gripper": clips.moved_objects | clips.gripper,
                "moving": clips.moving}[config.weight_parts]
    return object_weights(weighted, config.latent_size, config.object_weight)


def standardize(tokens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-channel standardization over all clips and tokens: (standardized, mean (D,), std (D,))."""
    mean = tokens.mean(dim=(0, 1))
    std = tokens.std(dim=(0, 1)).clamp_min(1e-6)
    return (tokens - mean) / std, mean, std


def fit_depth_latents(video: VideoDiT, depth: np.ndarray, batch: int = 256) -> torch.Tensor:
    """Set ``video.depth_mean`` / ``depth_std`` (per channel, over every clip, frame and cell) from
    depth (N, F+1, H, W) meters and return the standardized depth latents (N, F+1, D, h, w)."""
    size = (video.height, video.width)
    raw = torch.cat([pooled_log_depth(depth[i : i + batch], size, video.depth_subcells)
                     for i in range(0, len(depth), batch)])
    channels = raw.transpose(0, 2).flatten(1)  # (D, everything else)
    video.depth_mean.copy_(channels.mean(dim=1))
    video.depth_std.copy_(channels.std(dim=1).clamp_min(1e-3))
    return (raw - video.depth_mean.view(-1, 1, 1)) / video.depth_std.view(-1, 1, 1)


class WorldModelJob:
    """Clips + a frozen VAE (+ frozen teacher tokens) -> a trained video DiT of one variant."""

    kind = "world_model"

    def __init__(self, clips: Clips, vae: TinyVAE, config: WorldModelConfig,
                 geometry_targets: torch.Tensor | None = None) -> None:
        self.settings = config
        latents = encode_clips(vae, clips.rgb)
        if latents.shape[1] - 1 != config.num_frames:
            raise ValueError(f"clips have {latents.shape[1] - 1} future frames, the config says {config.num_frames}")
        self.ids = config.tokenizer().encode(list(clips.instructions))
        self.g0 = None
        geo_dim = 0
        if config.uses_geometry_targets:
            if geometry_targets is None:
                raise ValueError(f"variant {config.variant!r} needs geometry_targets")
            if geometry_targets.shape[:2] != (len(clips), config.num_frames * (config.latent_size // config.patch) ** 2):
                raise ValueError(f"geometry_targets has shape {tuple(geometry_targets.shape)}, "
                                 f"expected ({len(clips)}, tokens per clip, D)")
            self.g0, _, _ = standardize(geometry_targets.float())
            geo_dim = self.g0.shape[-1]
        self.module = JointObjective(config, geo_dim)
        video = self.module.video
        if video.depth_channels:  # tesseract: every frame's depth latent beside its VAE latent, I_0's included
            latents = torch.cat([latents, fit_depth_latents(video, clips.depth)], dim=2)
        self.first = latents[:, 0].contiguous()
        if config.residual:  # the scale of the data the flow sees: per-channel std of z_f - z_0
            change = latents[:, 1:] - latents[:, :1]
            video.residual_scale.copy_(change.transpose(0, 2).flatten(1).std(dim=1).clamp_min(1e-3))
        with torch.no_grad():
            self.latents = video.to_flow_space(latents[:, 1:], self.first).contiguous()
        self.weights = clip_weights(clips, config)
        self.mirrored = None  # config.mirror: the same clips mirrored left to right (latents, first, weights)
        if config.mirror:
            flipped = encode_clips(vae, np.ascontiguousarray(clips.rgb[:, :, :, ::-1]))
            with torch.no_grad():
                future = video.to_flow_space(flipped[:, 1:], flipped[:, 0]).contiguous()
            weights = torch.flip(self.weights, dims=[-1]) if self.weights is not None else None  # exact: 4x4 pooling
            self.mirrored = {"latents": future, "first": flipped[:, 0].contiguous(), "weights": weights}

    def batch(self, generator: torch.Generator, batch_size: int, device: torch.device) -> dict:
        index = random_indices(generator, len(self.latents), batch_size)
        latents = self.latents[index]
        out = {"latents": latents, "first": self.first[index], "ids": self.ids[index],
               "t": sample_times(batch_size, generator, mean=self.settings.time_mean, std=self.settings.time_std),
               "noise": torch.randn(latents.shape, generator=generator)}
        if self.weights is not None:
            out["weights"] = self.weights[index]
        if self.settings.instruction_dropout > 0:  # drawn last: without dropout the batch stream is unchanged
            dropped = torch.rand(batch_size, generator=generator) < self.settings.instruction_dropout
            out["ids"] = out["ids"].masked_fill(dropped[:, None], PAD_ID)
        if self.g0 is not None:
            g0 = self.g0[index]
            out.update(g0=g0, g_noise=torch.randn(g0.shape, generator=generator),
                       mask_scores=torch.rand(g0.shape[:2], generator=generator))
        if self.mirrored is not None:  # drawn last, as the dropout: the rest of the batch stream is unchanged
            flip = torch.rand(batch_size, generator=generator) < 0.5
            for key, mirrored in self.mirrored.items():
                if mirrored is not None:
                    out[key][flip] = mirrored[index[flip]]
        return {k: v.to(device) for k, v in out.items()}

    def config(self) -> dict:
        return self.settings.as_dict()

    def export(self, module: nn.Module) -> dict[str, torch.Tensor]:
        """Only the video DiT ships: the geometry branch is training-time only."""
        return module.video.state_dict()


TEACHER_DIM = 128  # channels of the dynamic teacher's tokens (the geometry DiT's target width)


def random_batch(config: WorldModelConfig, batch: int, geo_dim: int, generator: torch.Generator) -> dict:
    """A batch with the shapes of WorldModelJob.batch (random values; speed does not depend on them)."""
    video = config.build_video()
    tokens = video.num_tokens
    shape = (batch, config.num_frames, config.latent_channels, config.latent_size, config.latent_size)
    return {"latents": torch.randn(shape, generator=generator), "noise": torch.randn(shape, generator=generator),
            "first": torch.randn(shape[:1] + shape[2:], generator=generator),
            "ids": torch.randint(1, len(config.vocabulary), (batch, MAX_WORDS), generator=generator),
            "t": torch.rand(batch, generator=generator),
            "g0": torch.randn(batch, tokens, geo_dim, generator=generator),
            "g_noise": torch.randn(batch, tokens, geo_dim, generator=generator),
            "mask_scores": torch.rand(batch, tokens, generator=generator)}
