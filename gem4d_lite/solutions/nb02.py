"""Model answers to notebook 02's exercises."""

from __future__ import annotations

import torch


def exercise_0(x_t: torch.Tensor, v: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """x_t = (1 - t) x + t eps and v = eps - x give x = x_t - t v and eps = x_t + (1 - t) v; (B, 2), (B, 2), (B,)."""
    return x_t - t[:, None] * v, x_t + (1 - t[:, None]) * v


def exercise_1(objective, batch: dict) -> dict[str, torch.Tensor]:
    """alpha dL_geo/dm_t dm_t/dtheta for every video DiT parameter, by two autograd calls (zeros where it does not reach)."""
    named = [(n, p) for n, p in objective.video.named_parameters() if p.requires_grad]
    _, m_t = objective.video_loss(batch)
    l_geo = objective.geometry_loss(batch, m_t)
    d_m = torch.autograd.grad(l_geo, m_t, retain_graph=True)[0]
    through_m = torch.autograd.grad(m_t, [p for _, p in named], grad_outputs=d_m, allow_unused=True)
    alpha = objective.config.alpha
    return {n: alpha * (g if g is not None else torch.zeros_like(p)) for (n, p), g in zip(named, through_m)}


def exercise_1_blocks(mid_block: int, depth: int) -> list[int]:
    """m_t is block ``mid_block``'s output, so blocks 1..mid_block receive L_geo's gradient."""
    return list(range(1, mid_block + 1))


def exercise_2() -> dict:
    """At alpha = 0 the geometry term is exactly 0, and the geometry DiT (zero-initialized head) gets no gradient either."""
    return {"geometry_norm": 0.0, "geometry_dit_learns": False}


def exercise_3(num_tokens: int) -> dict:
    """The prediction ignores g_t once round(ratio N) = N tokens are masked (ratio 1 for N = 128: at 0.95,
    N - round(0.95 N) = 6 stay visible and attention spreads them to every token)."""
    grid = [round(0.05 * k, 2) for k in range(21)]
    return {"smallest_blind_ratio": min(r for r in grid if round(r * num_tokens) == num_tokens),
            "visible_at_0.95": num_tokens - round(0.95 * num_tokens)}
