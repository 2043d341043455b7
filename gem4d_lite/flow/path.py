"""The flow-matching path and its time convention (docs/design.md §4 Conventions; stated here once).

Convention used everywhere in gem4d_lite, as in the paper's text::

    x_t = (1 - t) * x_data + t * noise        t in [0, 1]
    v*  = d x_t / d t = noise - x_data         (the regression target)

so t = 0 is data and t = 1 is pure noise, and sampling integrates dx/dt = v(x, t)
from t = 1 (noise) DOWN to t = 0 (data) (see :mod:`gem4d_lite.flow.samplers`).

Other libraries flip t. REPA (sihyun-yu/REPA) uses t = 0 data like us, while
facebookresearch/flow_matching uses t = 1 data (``x_t = t x_1 + (1 - t) x_0`` with x_1 the
data), so its velocity is ``x_data - noise`` and its solvers run t = 0 -> 1. When comparing
with such code, substitute t -> 1 - t and negate the velocity.

Shapes: ``x_data`` and ``noise`` are (B, ...) with any trailing dims (e.g. (B, N, C) tokens
or (B, C, H, W) images); ``t`` is (B,), one time per sample, broadcast over trailing dims.
Bad input raises ``ValueError`` naming the argument and the problem (``TypeError`` for a
non-tensor argument).
"""

from __future__ import annotations

import torch

SCHEDULES = ("logit_normal", "uniform")


def _check_pair(x_data: torch.Tensor, noise: torch.Tensor) -> None:
    """Raise ValueError unless ``x_data`` and ``noise`` are tensors of the same shape (B, ...)."""
    for name, x in (("x_data", x_data), ("noise", noise)):
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
        if x.ndim < 1:
            raise ValueError(f"{name} must have shape (B, ...), got a 0-d tensor")
    if x_data.shape != noise.shape:
        raise ValueError(
            f"x_data and noise must have the same shape, got {tuple(x_data.shape)} "
            f"and {tuple(noise.shape)}"
        )


def _check_times(t: torch.Tensor, batch: int) -> None:
    """Raise ValueError unless ``t`` is a finite (batch,) tensor with values in [0, 1]."""
    if not isinstance(t, torch.Tensor):
        raise TypeError(f"t must be a torch.Tensor of shape ({batch},), got {type(t).__name__}")
    if t.shape != (batch,):
        raise ValueError(f"t must have shape (B,) = ({batch},), got {tuple(t.shape)}")
    if not torch.isfinite(t).all():
        raise ValueError("t must be finite, got NaN or inf")
    if (t < 0).any() or (t > 1).any():
        raise ValueError(
            f"t must lie in [0, 1] (0 = data, 1 = noise), got values in "
            f"[{t.min().item():.4g}, {t.max().item():.4g}]"
        )


def _expand(t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """(B,) times reshaped to (B, 1, ..., 1) so they broadcast against ``like`` (B, ...)."""
    return t.reshape((-1,) + (1,) * (like.ndim - 1)).to(like.dtype)


def interpolate(x_data: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Point on the straight path: ``x_t = (1 - t) x_data + t noise``.

    Args:
        x_data: (B, ...) clean samples (t = 0).
        noise: (B, ...) Gaussian noise (t = 1), same shape as ``x_data``.
        t: (B,) times in [0, 1].

    Returns:
        (B, ...) noisy samples x_t.
    """
    _check_pair(x_data, noise)
    _check_times(t, x_data.shape[0])
    tb = _expand(t, x_data)
    return (1 - tb) * x_data + tb * noise


def target_velocity(x_data: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """Velocity of the straight path, ``v* = d x_t / dt = noise - x_data`` (independent of t).

    Args:
        x_data: (B, ...) clean samples.
        noise: (B, ...) noise, same shape.

    Returns:
        (B, ...) target velocity.
    """
    _check_pair(x_data, noise)
    return noise - x_data


def sample_times(
    batch: int,
    generator: torch.Generator | None = None,
    schedule: str = "logit_normal",
    mean: float = 0.8,
    std: float = 0.8,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Training times t, shape (batch,).

    ``"logit_normal"`` (default): ``t = sigmoid(mean + std * N(0, 1))``, in (0, 1). With the
    default mean 0.8 > 0 it is biased toward high noise (t near 1), which docs/design.md §9
    found necessary for a CPU-sized model (as in SD3). ``"uniform"``: t ~ U[0, 1).

    Args:
        batch: number of times, >= 1.
        generator: torch.Generator for reproducibility (None uses the global RNG).
        schedule: ``"logit_normal"`` or ``"uniform"``.
        mean, std: location and scale (std > 0) of the logit-normal; ignored for uniform.
        dtype: floating dtype of the result.

    Returns:
        (batch,) tensor of times.
    """
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ValueError(f"batch must be a positive int, got {batch!r}")
    if schedule == "logit_normal":
        if not (std > 0):
            raise ValueError(f"std must be > 0 for the logit-normal schedule, got {std}")
        z = torch.randn(batch, generator=generator, dtype=dtype)
        return torch.sigmoid(mean + std * z)
    if schedule == "uniform":
        return torch.rand(batch, generator=generator, dtype=dtype)
    raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
