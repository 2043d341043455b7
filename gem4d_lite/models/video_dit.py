"""The video DiT (paper section 3.2: backbone E + head U; docs/design.md §1.2 and §9).

Predicts the flow velocity ``v = noise - x_data`` (:mod:`gem4d_lite.flow.path`; t = 0 data,
t = 1 noise) of a noised latent clip of ``num_frames`` FUTURE frames, given

- the clean latent of the first frame I_0, concatenated on the CHANNEL axis to every noisy
  frame (image-to-video conditioning, docs/design.md §9), so each patch token sees
  ``[x_t frame, I_0]`` at its location;
- an instruction as token ids (B, L), L = ``instruction_length`` (padded with id 0): learned
  word embeddings, CONCATENATED in order and mapped by a small MLP to the hidden size (a mean
  would confuse "the red block to the blue target" with "the blue block to the red target"),
  added to the timestep embedding; the sum is the adaLN condition of every block. With
  ``instruction_tokens`` the words ALSO enter the attention: each word embedding, mapped to the
  hidden size and given a learned position, is one more token in front of the video tokens, so
  every video token can attend to "red" and "block" themselves (CogVideoX's joint attention over
  text and video tokens; Wan2.2 cross-attends to its text tokens). The word tokens are dropped
  before m_t and the final layer, so the geometry branch and the output see video tokens only.

Residual parameterization (``residual=True``): the flow runs over the CHANGE of each future
latent from I_0's, ``x = (z_f - z_0) / residual_scale`` (``residual_scale`` (C,) a buffer set
from the training data's per-channel std of z_f - z_0), so that "nothing changes" is the
zero point of the data space and the model only has to learn what moves. Use
:meth:`VideoDiT.to_flow_space` / :meth:`VideoDiT.from_flow_space` to go between latents and
the flow's data space; without ``residual`` both are the identity.

Depth channels (``depth_subcells`` s > 0; the ``tesseract`` baseline, TesserAct in miniature):
every latent cell also carries D = s * s standardized log-depth values (:func:`pooled_log_depth`:
the frame's log depth average-pooled to (s H, s W), then s x s space-to-depth), appended to the
C latent channels, so the flow runs over C + D channels per cell (``channels``) and the same tokens
generate both. The first frame's depth latent is concatenated to I_0's latent (``first_latent`` is
then (B, C + D, H, W)), as TesserAct conditions on the first frame's RGB and depth. The per-channel
mean and std of the pooled log depth are buffers (``depth_mean``, ``depth_std``, set from the training
data like ``residual_scale``), so a checkpoint turns its own depth channels back into meters
(:meth:`VideoDiT.depth_meters`). With s = 0 (every other variant) nothing of this exists: the module,
its state dict and its outputs are exactly those of a model without depth.

Tokens: each frame is cut into p x p latent patches (``patchify``), linearly embedded, plus
frozen sin-cos (t, y, x) positions. ``m_t`` = the tokens after block ``mid_block``
(1-indexed, as REPA's ``encoder_depth``), returned WITHOUT detaching so a geometry loss on
them trains blocks 1..mid_block (paper Eq. 8).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from gem4d_lite.models.dit import (
    DiTBlock,
    FinalLayer,
    TimestepEmbedder,
    init_dit_weights,
    patchify,
    sincos_space_time_embedding,
    unpatchify,
)


class VideoDiT(nn.Module):
    """Latent video DiT conditioned on I_0 (channel concat) and an instruction (adaLN).

    Args:
        latent_channels: C of the VAE latent.
        latent_size: H = W of the latent (an int), or (H, W); divisible by ``patch``.
        num_frames: F, future frames predicted per clip.
        patch: latent patch size p.
        hidden: token width.
        depth: number of DiT blocks.
        heads: attention heads.
        vocab_size: instruction token vocabulary.
        mid_block: m_t is the output of this block, 1 <= mid_block <= depth.
        instruction_length: L, token ids per instruction.
        word_dim: width of a word embedding.
        residual: generate latent changes from I_0 instead of latents (see the module docstring).
        depth_subcells: s; > 0 adds D = s * s depth channels per latent cell (module docstring).
        instruction_tokens: the words also enter the attention as L tokens (module docstring).
    """

    def __init__(
        self,
        latent_channels: int,
        latent_size: int | tuple[int, int],
        num_frames: int,
        patch: int = 2,
        hidden: int = 128,
        depth: int = 6,
        heads: int = 4,
        vocab_size: int = 64,
        mid_block: int = 2,
        instruction_length: int = 12,
        word_dim: int = 32,
        residual: bool = False,
        depth_subcells: int = 0,
        instruction_tokens: bool = False,
    ) -> None:
        super().__init__()
        height, width = (latent_size, latent_size) if isinstance(latent_size, int) else latent_size
        if height % patch or width % patch:
            raise ValueError(f"latent_size {(height, width)} must be divisible by patch {patch}")
        if not 1 <= mid_block <= depth:
            raise ValueError(f"mid_block must lie in [1, depth={depth}], got {mid_block}")
        if depth_subcells < 0:
            raise ValueError(f"depth_subcells must be >= 0, got {depth_subcells}")
        self.latent_channels = latent_channels
        self.depth_subcells = depth_subcells
        self.depth_channels = depth_subcells * depth_subcells
        self.channels = latent_channels + self.depth_channels  # per latent cell of the flow
        self.height, self.width = height, width
        self.num_frames = num_frames
        self.patch = patch
        self.hidden = hidden
        self.mid_block = mid_block
        self.grid = (num_frames, height // patch, width // patch)
        self.num_tokens = num_frames * self.grid[1] * self.grid[2]
        self.residual = residual
        self.register_buffer("residual_scale", torch.ones(self.channels))  # (C + D,), set from data
        if self.depth_channels:  # (D,) statistics of the pooled log depth (log meters), set from data
            self.register_buffer("depth_mean", torch.zeros(self.depth_channels))
            self.register_buffer("depth_std", torch.ones(self.depth_channels))

        # Input token = patch of [noisy frame, clean I_0] -> 2 (C + D) channels per latent pixel.
        self.x_embedder = nn.Linear(patch * patch * 2 * self.channels, hidden)
        self.t_embedder = TimestepEmbedder(hidden)
        self.instruction_length = instruction_length
        self.instruction_embedder = nn.Embedding(vocab_size, word_dim)
        self.instruction_mlp = nn.Sequential(
            nn.Linear(instruction_length * word_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden)
        )
        self.register_buffer(
            "pos_embed", sincos_space_time_embedding(*self.grid, hidden)[None], persistent=False
        )  # (1, N, hidden), frozen
        if instruction_tokens:  # absent otherwise: the state dict is exactly that of a model without them
            self.word_tokens = nn.Linear(word_dim, hidden)
            self.word_positions = nn.Parameter(torch.zeros(1, instruction_length, hidden))  # (1, L, hidden)
        self.instruction_tokens = instruction_tokens
        self.blocks = nn.ModuleList(DiTBlock(hidden, heads) for _ in range(depth))
        self.final_layer = FinalLayer(hidden, patch * patch * self.channels)

        init_dit_weights(self)
        nn.init.normal_(self.instruction_embedder.weight, std=0.02)  # as DiT's label table
        if instruction_tokens:
            nn.init.normal_(self.word_positions, std=0.02)

    def to_flow_space(self, future_latents: torch.Tensor, first_latent: torch.Tensor) -> torch.Tensor:
        """Latents (B, F, C, H, W) of the future frames -> the flow's data x (same shape)."""
        if not self.residual:
            return future_latents
        return (future_latents - first_latent.unsqueeze(1)) / self.residual_scale.view(1, 1, -1, 1, 1)

    def from_flow_space(self, x: torch.Tensor, first_latent: torch.Tensor) -> torch.Tensor:
        """The flow's data x (B, F, C, H, W) -> latents of the future frames (inverse of to_flow_space)."""
        if not self.residual:
            return x
        return x * self.residual_scale.view(1, 1, -1, 1, 1) + first_latent.unsqueeze(1)

    def depth_latent(self, depth: torch.Tensor) -> torch.Tensor:
        """Depth maps (..., H_img, W_img) in meters -> standardized depth latents (..., D, H, W)."""
        self._require_depth()
        raw = pooled_log_depth(depth, (self.height, self.width), self.depth_subcells)
        return (raw - self.depth_mean.view(-1, 1, 1)) / self.depth_std.view(-1, 1, 1)

    def depth_meters(self, depth_latent: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Depth latents (..., D, H, W) -> meters (..., size[0], size[1]).

        De-standardized, s x s depth-to-space to (s H, s W) log depth, bilinearly resized (in log
        depth) to ``size``, the image resolution, and exponentiated.
        """
        self._require_depth()
        lead = depth_latent.shape[:-3]
        raw = depth_latent * self.depth_std.view(-1, 1, 1) + self.depth_mean.view(-1, 1, 1)
        log_depth = F.pixel_shuffle(raw.reshape(-1, *raw.shape[-3:]), self.depth_subcells)  # (n, 1, sH, sW)
        log_depth = F.interpolate(log_depth, size=tuple(size), mode="bilinear", align_corners=False)
        return log_depth.exp().reshape(*lead, *size)

    def split_channels(self, latents: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., C + D, H, W) -> (VAE latents (..., C, H, W), depth latents (..., D, H, W))."""
        return latents[..., : self.latent_channels, :, :], latents[..., self.latent_channels :, :, :]

    def _require_depth(self) -> None:
        if not self.depth_channels:
            raise ValueError("this video DiT has no depth channels (depth_subcells = 0)")

    def condition(self, t: torch.Tensor, instruction_ids: torch.Tensor) -> torch.Tensor:
        """adaLN condition: t (B,), instruction_ids (B, L) long -> (B, hidden)."""
        words = self.instruction_embedder(instruction_ids).flatten(1)  # (B, L * word_dim), in order
        return self.t_embedder(t) + self.instruction_mlp(words)

    def forward(
        self,
        x_t: torch.Tensor,
        t: torch.Tensor,
        first_latent: torch.Tensor,
        instruction_ids: torch.Tensor,
        return_mid: bool = False,
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Velocity of the noised clip.

        Args:
            x_t: (B, F, C + D, H, W) noised latents of the future frames (D = 0 without depth).
            t: (B,) flow times in [0, 1].
            first_latent: (B, C + D, H, W) clean latent of I_0 (and its depth latent).
            instruction_ids: (B, L) long token ids.
            return_mid: also return m_t.

        Returns:
            velocity (B, F, C + D, H, W); with ``return_mid``, ``(velocity, m_t)`` where
            m_t (B, N, hidden), N = F * (H/p) * (W/p), is the output of block ``mid_block``
            (still attached to the graph).
        """
        expected = (self.num_frames, self.channels, self.height, self.width)
        if x_t.ndim != 5 or tuple(x_t.shape[1:]) != expected:
            raise ValueError(f"x_t must have shape (B, {expected}), got {tuple(x_t.shape)}")
        b = x_t.shape[0]
        if tuple(first_latent.shape) != (b,) + expected[1:]:
            raise ValueError(
                f"first_latent must have shape {(b,) + expected[1:]}, got {tuple(first_latent.shape)}"
            )
        if t.shape != (b,):
            raise ValueError(f"t must have shape ({b},), got {tuple(t.shape)}")
        if tuple(instruction_ids.shape) != (b, self.instruction_length):
            raise ValueError(
                f"instruction_ids must have shape ({b}, {self.instruction_length}), "
                f"got {tuple(instruction_ids.shape)}"
            )

        frames = torch.cat([x_t, first_latent.unsqueeze(1).expand_as(x_t)], dim=2)  # (B,F,2C,H,W)
        x = self.x_embedder(patchify(frames, self.patch)) + self.pos_embed  # (B, N, hidden)
        c = self.condition(t, instruction_ids)
        first_video_token = 0
        if self.instruction_tokens:
            first_video_token = self.instruction_length
            word_tokens = self.word_tokens(self.instruction_embedder(instruction_ids)) + self.word_positions
            x = torch.cat([word_tokens, x], dim=1)  # (B, L + N, hidden)
        m_t = None
        for index, block in enumerate(self.blocks, start=1):
            x = block(x, c)
            if index == self.mid_block:
                m_t = x[:, first_video_token:]
        tokens = self.final_layer(x[:, first_video_token:], c)  # (B, N, p*p*C)
        velocity = unpatchify(tokens, self.num_frames, self.channels, self.height, self.width, self.patch)
        return (velocity, m_t) if return_mid else velocity


def pooled_log_depth(depth: torch.Tensor, size: tuple[int, int], subcells: int) -> torch.Tensor:
    """Depth (..., H_img, W_img) meters -> log depth per latent cell (..., s * s, size[0], size[1]).

    log of the depth (clamped to [1 mm, 1 km]) average-pooled to (s size[0], s size[1]), then
    s x s space-to-depth (channel k = row (k // s), column (k % s) inside the cell).
    """
    x = torch.as_tensor(depth, dtype=torch.float32).clamp(1e-3, 1e3).log()
    lead, (h, w) = x.shape[:-2], x.shape[-2:]
    pooled = F.adaptive_avg_pool2d(x.reshape(-1, 1, h, w), (subcells * size[0], subcells * size[1]))
    return F.pixel_unshuffle(pooled, subcells).reshape(*lead, subcells * subcells, *size)
