"""The geometry DiT (paper section 3.3, Eq. 8; docs/design.md §1.3).

A small DiT predicting the flow velocity of noised geometry tokens g_t (B, N, geo_dim)
(teacher features g_0 noised with :func:`gem4d_lite.flow.path.interpolate`; t = 0 data,
t = 1 noise). Its ONLY scene input is m_t (B, N, hidden_in), the video DiT's mid-level
tokens, projected linearly and added token by token: it never sees pixels, camera or depth,
so whatever it needs about the scene must be in m_t, and the gradient of its loss reaches
the video backbone through m_t. Its adaLN condition is its own timestep embedding only.

The mask M (:meth:`GeometryDiT.mask_tokens`) replaces a random fraction of the noised
geometry tokens by a learned mask token, so those must be inferred from m_t alone.
"""

from __future__ import annotations

import torch
from torch import nn

from gem4d_lite.models.dit import (
    DiTBlock,
    FinalLayer,
    TimestepEmbedder,
    init_dit_weights,
    sincos_1d,
)


class GeometryDiT(nn.Module):
    """DiT over noised geometry tokens, reading the video DiT only through m_t.

    Args:
        geo_dim: channels of a geometry token.
        hidden_in: width of m_t (the video DiT's hidden size).
        hidden: this model's token width (even).
        depth: number of DiT blocks.
        heads: attention heads.
        num_tokens: N, tokens per clip (keyword-only); sets the frozen 1-D sin-cos positions.
    """

    def __init__(
        self,
        geo_dim: int,
        hidden_in: int,
        hidden: int = 96,
        depth: int = 2,
        heads: int = 4,
        *,
        num_tokens: int,
    ) -> None:
        super().__init__()
        self.geo_dim = geo_dim
        self.hidden_in = hidden_in
        self.num_tokens = num_tokens
        self.g_embedder = nn.Linear(geo_dim, hidden)
        self.m_projection = nn.Linear(hidden_in, hidden)
        self.t_embedder = TimestepEmbedder(hidden)
        self.register_buffer(
            "pos_embed", sincos_1d(torch.arange(num_tokens), hidden)[None], persistent=False
        )  # (1, N, hidden)
        self.blocks = nn.ModuleList(DiTBlock(hidden, heads) for _ in range(depth))
        self.final_layer = FinalLayer(hidden, geo_dim)
        self.mask_token = nn.Parameter(torch.zeros(geo_dim))
        init_dit_weights(self)
        nn.init.normal_(self.mask_token, std=0.02)

    def forward(self, g_t: torch.Tensor, t: torch.Tensor, m_t: torch.Tensor) -> torch.Tensor:
        """Velocity of the noised geometry tokens.

        Args:
            g_t: (B, N, geo_dim) noised (and possibly masked) geometry tokens.
            t: (B,) flow times in [0, 1].
            m_t: (B, N, hidden_in) video DiT mid-level tokens (the only scene input).

        Returns:
            (B, N, geo_dim) predicted velocity.
        """
        b = g_t.shape[0]
        if tuple(g_t.shape[1:]) != (self.num_tokens, self.geo_dim):
            raise ValueError(
                f"g_t must have shape (B, {self.num_tokens}, {self.geo_dim}), got {tuple(g_t.shape)}"
            )
        if tuple(m_t.shape) != (b, self.num_tokens, self.hidden_in):
            raise ValueError(
                f"m_t must have shape ({b}, {self.num_tokens}, {self.hidden_in}), got {tuple(m_t.shape)}"
            )
        if t.shape != (b,):
            raise ValueError(f"t must have shape ({b},), got {tuple(t.shape)}")
        x = self.g_embedder(g_t) + self.m_projection(m_t) + self.pos_embed
        c = self.t_embedder(t)
        for block in self.blocks:
            x = block(x, c)
        return self.final_layer(x, c)

    def mask_tokens(
        self,
        g_t: torch.Tensor,
        ratio: float,
        generator: torch.Generator | None = None,
        scores: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The mask M: replace ``round(ratio * N)`` random tokens per sample by the mask token.

        Args:
            g_t: (B, N, geo_dim) noised geometry tokens.
            ratio: fraction in [0, 1] of tokens to mask.
            generator: torch.Generator for reproducibility (None: global RNG).
            scores: optional (B, N) random scores drawn beforehand (the lowest are masked);
                overrides ``generator``, so a batch can carry its own randomness.

        Returns:
            (masked g_t (B, N, geo_dim), mask (B, N) bool, True = replaced). The masked g_t
            is differentiable w.r.t. the mask token.
        """
        if not 0.0 <= float(ratio) <= 1.0:
            raise ValueError(f"ratio must lie in [0, 1], got {ratio}")
        b, n, _ = g_t.shape
        count = round(float(ratio) * n)
        if scores is None:
            scores = torch.rand(b, n, generator=generator, device=g_t.device)
        elif tuple(scores.shape) != (b, n):
            raise ValueError(f"scores must have shape ({b}, {n}), got {tuple(scores.shape)}")
        chosen = scores.argsort(dim=1)[:, :count]
        mask = torch.zeros(b, n, dtype=torch.bool, device=g_t.device)
        mask.scatter_(1, chosen, True)
        masked = torch.where(mask.unsqueeze(-1), self.mask_token.to(g_t.dtype), g_t)
        return masked, mask
