"""Fit a tiny MLP velocity model on a 2D two-Gaussian mixture with flow_matching_loss."""

from __future__ import annotations

import torch
from torch import nn

from gem4d_lite.flow.losses import flow_matching_loss
from gem4d_lite.flow.path import interpolate, sample_times
from gem4d_lite.flow.samplers import sample

MODES = torch.tensor([[-2.0, 0.0], [2.0, 0.0]])
MODE_STD = 0.2


def mixture(n: int, g: torch.Generator) -> torch.Tensor:
    """(n, 2) samples, each from one of the two modes with probability 1/2."""
    which = torch.randint(0, 2, (n,), generator=g)
    return MODES[which] + MODE_STD * torch.randn(n, 2, generator=g)


class TinyVelocity(nn.Module):
    """v(x, t): (B, 2), (B,) -> (B, 2); t enters through a few Fourier features."""

    def __init__(self, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(2 + 6, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, 2)
        )

    def forward(self, x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        freqs = torch.tensor([1.0, 2.0, 4.0]) * torch.pi
        tf = torch.cat([torch.sin(t[:, None] * freqs), torch.cos(t[:, None] * freqs)], dim=1)
        return self.net(torch.cat([x, tf], dim=1))


def test_mlp_learns_two_gaussian_mixture():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    model = TinyVelocity()
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = []
    for _ in range(600):
        x0 = mixture(256, g)
        eps = torch.randn(256, 2, generator=g)
        # Uniform t: this toy needs the low-noise end as much as the high-noise end.
        t = sample_times(256, g, schedule="uniform")
        loss = flow_matching_loss(model(interpolate(x0, eps, t), t), x0, eps)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    first, last = sum(losses[:50]) / 50, sum(losses[-50:]) / 50
    assert last < 0.7 * first, (first, last)

    model.eval()
    noise = torch.randn(2000, 2, generator=torch.Generator().manual_seed(1))
    x = sample(model, noise, steps=20, method="euler")
    dist = torch.cdist(x, MODES)  # (2000, 2)
    nearest = dist.argmin(dim=1)
    near = dist.min(dim=1).values < 0.75  # ~3.75 mode stds
    assert near.float().mean() > 0.8
    left = (nearest[near] == 0).float().mean().item()
    assert 0.4 < left < 0.6, left
