"""Fixed-step ODE samplers from noise (t = 1) to data (t = 0).

Integrates ``dx/dt = v(x, t)`` on a uniform time grid
``t_k = t_start + k (t_end - t_start) / steps``, k = 0..steps, so dt is NEGATIVE for the
default 1 -> 0 direction (time convention: :mod:`gem4d_lite.flow.path`).
``steps`` counts solver steps, not velocity evaluations: Euler uses 1 evaluation per step,
Heun and midpoint 2. ``steps = 1`` is allowed and takes one single step from t_start to
t_end (like flow_matching's ODESolver on a ``time_grid`` of [0, 1] without a step size).
Common choices: Euler with 20 steps (REPA's default), midpoint (flow_matching notebooks).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import torch

VelocityFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
METHODS = ("euler", "heun", "midpoint")


def _velocity(velocity_fn: VelocityFn, x: torch.Tensor, t: float) -> torch.Tensor:
    """``velocity_fn(x, t)`` with t as a (B,) tensor; checks the output shape."""
    tb = torch.full((x.shape[0],), float(t), dtype=x.dtype, device=x.device)
    v = velocity_fn(x, tb)
    if not isinstance(v, torch.Tensor) or v.shape != x.shape:
        got = tuple(v.shape) if isinstance(v, torch.Tensor) else type(v).__name__
        raise ValueError(f"velocity_fn must return a tensor of shape {tuple(x.shape)}, got {got}")
    return v


@torch.no_grad()
def sample(
    velocity_fn: VelocityFn,
    noise: torch.Tensor,
    steps: int,
    method: str = "euler",
    t_start: float = 1.0,
    t_end: float = 0.0,
) -> torch.Tensor:
    """Integrate ``dx/dt = velocity_fn(x, t)`` from ``t_start`` to ``t_end`` starting at ``noise``.

    Args:
        velocity_fn: maps x (B, ...) and t (B,) to a velocity (B, ...).
        noise: (B, ...) starting point x at ``t_start`` (Gaussian noise for t_start = 1).
        steps: number of uniform solver steps, >= 1.
        method: ``"euler"``, ``"heun"`` (explicit trapezoid, 2nd order) or ``"midpoint"``
            (2nd order).
        t_start, t_end: integration limits in [0, 1]; the default 1 -> 0 goes noise -> data.

    Returns:
        (B, ...) x at ``t_end``. Runs under ``torch.no_grad()``; deterministic given
        ``noise`` (and a deterministic ``velocity_fn``).
    """
    if not isinstance(noise, torch.Tensor) or noise.ndim < 1:
        raise ValueError("noise must be a torch.Tensor of shape (B, ...)")
    if not torch.isfinite(noise).all():
        raise ValueError("noise must be finite, got NaN or inf")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps must be an int >= 1, got {steps!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    for name, value in (("t_start", t_start), ("t_end", t_end)):
        if not 0.0 <= float(value) <= 1.0:
            raise ValueError(f"{name} must lie in [0, 1], got {value}")

    grid = torch.linspace(float(t_start), float(t_end), steps + 1, dtype=torch.float64).tolist()
    x = noise.clone()
    for t, t_next in itertools.pairwise(grid):
        dt = t_next - t
        if method == "euler":
            x = x + dt * _velocity(velocity_fn, x, t)
        elif method == "midpoint":
            k1 = _velocity(velocity_fn, x, t)
            x_mid = x + 0.5 * dt * k1
            x = x + dt * _velocity(velocity_fn, x_mid, t + 0.5 * dt)
        else:  # heun
            k1 = _velocity(velocity_fn, x, t)
            k2 = _velocity(velocity_fn, x + dt * k1, t_next)
            x = x + 0.5 * dt * (k1 + k2)
    return x
