"""Shared DiT pieces, as in facebookresearch/DiT (models.py), at gem4d_lite scale.

- :class:`TimestepEmbedder`: 256-d sinusoid of t -> Linear -> SiLU -> Linear.
- :func:`modulate`: adaLN ``x * (1 + scale) + shift``.
- :class:`DiTBlock`: adaLN-Zero transformer block (LayerNorm without affine; SiLU -> Linear
  giving shift/scale/gate for attention and MLP; gates start at zero).
- :class:`FinalLayer`: adaLN shift/scale -> Linear to the output channels (zero-initialized).
- :func:`sincos_space_time_embedding`: frozen sin-cos positions over (t, y, x) tokens.
- :func:`patchify` / :func:`unpatchify`: (B, F, C, H, W) latents <-> (B, F*h*w, p*p*C) tokens.

Time convention: t in [0, 1], t = 0 data, t = 1 noise (:mod:`gem4d_lite.flow.path`).
DiT itself embeds integer diffusion steps 0..999; we multiply t by ``time_scale = 1000``
before the sinusoid so its frequencies see a comparable range.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """adaLN modulation ``x * (1 + scale) + shift``.

    Args:
        x: (B, N, D) tokens.
        shift, scale: (B, D) per-sample modulation, broadcast over the N tokens.

    Returns:
        (B, N, D).
    """
    return torch.addcmul(shift.unsqueeze(1), x, 1 + scale.unsqueeze(1))  # one fused kernel, not two


def timestep_sinusoid(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Sinusoidal embedding of (possibly fractional) times, as DiT's ``timestep_embedding``.

    Args:
        t: (B,) times (already scaled).
        dim: embedding size.
        max_period: controls the lowest frequency.

    Returns:
        (B, dim) ``[cos(t * f_k), sin(t * f_k)]`` with ``f_k = max_period^(-k / (dim/2))``
        (zero-padded by one channel when ``dim`` is odd).
    """
    half = dim // 2
    freqs = torch.exp(
        -math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half
    )
    args = t.float()[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)
    return emb


class TimestepEmbedder(nn.Module):
    """Embed flow times t (B,) into (B, hidden): 256-d sinusoid -> Linear -> SiLU -> Linear."""

    def __init__(self, hidden: int, frequency_dim: int = 256, time_scale: float = 1000.0) -> None:
        super().__init__()
        self.frequency_dim = frequency_dim
        self.time_scale = time_scale
        self.mlp = nn.Sequential(
            nn.Linear(frequency_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden)
        )
        self.init_special()

    def init_special(self) -> None:
        """DiT's init for the t-embedder: weights normal(std=0.02), zero biases."""
        for layer in (self.mlp[0], self.mlp[2]):
            nn.init.normal_(layer.weight, std=0.02)
            nn.init.zeros_(layer.bias)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        """t: (B,) in [0, 1] -> (B, hidden)."""
        freq = timestep_sinusoid(t * self.time_scale, self.frequency_dim)
        return self.mlp(freq.to(self.mlp[0].weight.dtype))


class Attention(nn.Module):
    """Multi-head self-attention (qkv Linear -> scaled dot-product -> output Linear)."""

    def __init__(self, hidden: int, heads: int) -> None:
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden ({hidden}) must be divisible by heads ({heads})")
        self.heads = heads
        self.qkv = nn.Linear(hidden, 3 * hidden)
        self.proj = nn.Linear(hidden, hidden)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, N, D) -> (B, N, D)."""
        b, n, d = x.shape
        q, k, v = self.qkv(x).reshape(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, k, v)  # (B, heads, N, D/heads)
        return self.proj(out.transpose(1, 2).reshape(b, n, d))


class DiTBlock(nn.Module):
    """adaLN-Zero DiT block.

    ``x = x + gate_msa * attn(modulate(norm1(x), shift_msa, scale_msa))``
    ``x = x + gate_mlp * mlp(modulate(norm2(x), shift_mlp, scale_mlp))``
    with the six (B, hidden) modulations from ``SiLU -> Linear(6 * hidden)`` of the condition.
    That Linear is zero-initialized, so a fresh block is the identity.
    """

    def __init__(self, hidden: int, heads: int, mlp_ratio: float = 4.0) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.attn = Attention(hidden, heads)
        self.norm2 = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        mlp_hidden = int(hidden * mlp_ratio)
        self.mlp = nn.Sequential(
            nn.Linear(hidden, mlp_hidden),
            nn.GELU(approximate="tanh"),
            nn.Linear(mlp_hidden, hidden),
        )
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 6 * hidden))
        self.init_special()

    def init_special(self) -> None:
        """adaLN-Zero: the modulation Linear starts at zero (gates 0, block = identity)."""
        nn.init.zeros_(self.adaLN_modulation[1].weight)
        nn.init.zeros_(self.adaLN_modulation[1].bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """x: (B, N, hidden) tokens, c: (B, hidden) condition -> (B, N, hidden).

        The gated residuals ``x + gate * f(x)`` are written as ``torch.addcmul`` (one fused kernel
        instead of a multiply and an add, the same values up to float rounding).
        """
        shift_msa, scale_msa, gate_msa, shift_mlp, scale_mlp, gate_mlp = self.adaLN_modulation(
            c
        ).chunk(6, dim=-1)
        x = torch.addcmul(x, gate_msa.unsqueeze(1), self.attn(modulate(self.norm1(x), shift_msa, scale_msa)))
        return torch.addcmul(x, gate_mlp.unsqueeze(1), self.mlp(modulate(self.norm2(x), shift_mlp, scale_mlp)))


class FinalLayer(nn.Module):
    """adaLN shift/scale -> Linear(hidden, out_dim); both Linears zero-initialized.

    A model ending in this layer outputs exactly zero at initialization.
    """

    def __init__(self, hidden: int, out_dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(hidden, elementwise_affine=False, eps=1e-6)
        self.linear = nn.Linear(hidden, out_dim)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(hidden, 2 * hidden))
        self.init_special()

    def init_special(self) -> None:
        """Zero the modulation and output Linears (the model's output starts at exactly 0)."""
        for layer in (self.linear, self.adaLN_modulation[1]):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        """x: (B, N, hidden), c: (B, hidden) -> (B, N, out_dim)."""
        shift, scale = self.adaLN_modulation(c).chunk(2, dim=-1)
        return self.linear(modulate(self.norm(x), shift, scale))


def sincos_1d(positions: torch.Tensor, dim: int) -> torch.Tensor:
    """DiT's 1-D sin-cos embedding: (M,) positions -> (M, dim) ``[sin(pos w_k), cos(pos w_k)]``.

    ``w_k = 10000^(-k / (dim/2))``, k = 0..dim/2-1; ``dim`` must be even.
    """
    if dim % 2:
        raise ValueError(f"dim must be even, got {dim}")
    omega = 1.0 / 10000 ** (torch.arange(dim // 2, dtype=torch.float64) / (dim / 2))
    args = positions.to(torch.float64)[:, None] * omega[None]
    return torch.cat([torch.sin(args), torch.cos(args)], dim=1).float()


def sincos_space_time_embedding(frames: int, height: int, width: int, dim: int) -> torch.Tensor:
    """Frozen sin-cos positions for a (frames, height, width) token grid.

    Channel split: the first ``dim/2`` channels encode the frame index t, the next ``dim/4``
    the row y and the last ``dim/4`` the column x (each a DiT 1-D sin-cos embedding), so time
    gets as many channels as the two spatial axes together, as in DiT's 2-D split of y and x.
    ``dim`` must be divisible by 8.

    Returns:
        (frames * height * width, dim) float32, tokens ordered t-major, then y, then x
        (the order of :func:`patchify`). Deterministic; no parameters.
    """
    for name, value in (("frames", frames), ("height", height), ("width", width)):
        if value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
    if dim % 8:
        raise ValueError(f"dim must be divisible by 8 (t: dim/2, y: dim/4, x: dim/4), got {dim}")
    tt, yy, xx = torch.meshgrid(
        torch.arange(frames), torch.arange(height), torch.arange(width), indexing="ij"
    )
    return torch.cat(
        [
            sincos_1d(tt.reshape(-1), dim // 2),
            sincos_1d(yy.reshape(-1), dim // 4),
            sincos_1d(xx.reshape(-1), dim // 4),
        ],
        dim=1,
    )


def patchify(x: torch.Tensor, patch: int) -> torch.Tensor:
    """Cut latents into non-overlapping p x p patches.

    Args:
        x: (B, F, C, H, W) with H and W divisible by ``patch``.
        patch: p.

    Returns:
        (B, F * (H/p) * (W/p), p * p * C) tokens, ordered (frame, row, column); each token's
        channels are ordered (patch row, patch column, channel) as in DiT's unpatchify.
    """
    if x.ndim != 5:
        raise ValueError(f"x must have shape (B, F, C, H, W), got {tuple(x.shape)}")
    b, f, c, h, w = x.shape
    if h % patch or w % patch:
        raise ValueError(f"H and W ({h}, {w}) must be divisible by patch ({patch})")
    x = x.reshape(b, f, c, h // patch, patch, w // patch, patch)
    x = x.permute(0, 1, 3, 5, 4, 6, 2)  # (B, F, h, w, p, p, C)
    return x.reshape(b, f * (h // patch) * (w // patch), patch * patch * c)


def unpatchify(
    tokens: torch.Tensor, frames: int, channels: int, height: int, width: int, patch: int
) -> torch.Tensor:
    """Inverse of :func:`patchify`: (B, F*(H/p)*(W/p), p*p*C) -> (B, F, C, H, W)."""
    b, n, d = tokens.shape
    h, w = height // patch, width // patch
    if n != frames * h * w or d != patch * patch * channels:
        raise ValueError(
            f"tokens must have shape (B, {frames * h * w}, {patch * patch * channels}), "
            f"got {tuple(tokens.shape)}"
        )
    x = tokens.reshape(b, frames, h, w, patch, patch, channels)
    x = x.permute(0, 1, 6, 2, 4, 3, 5)  # (B, F, C, h, p, w, p)
    return x.reshape(b, frames, channels, height, width)


def init_dit_weights(model: nn.Module) -> None:
    """DiT's init order: xavier-uniform weights and zero biases for every nn.Linear, then each
    submodule's ``init_special`` (t-embedder normal(0.02), adaLN-Zero, zero final layer)."""
    for m in model.modules():
        if isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    for m in model.modules():
        if isinstance(m, (TimestepEmbedder, DiTBlock, FinalLayer)):
            m.init_special()
