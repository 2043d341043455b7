"""Losses of paper section 3.2: flow-matching MSE, REPA's negative cosine alignment, and the
Geometry Forcing baseline's angular + scale alignment.

Time convention: see :mod:`gem4d_lite.flow.path` (target velocity ``noise - x_data``).
Bad input raises ``ValueError`` naming the argument and the problem (``TypeError`` for a
non-tensor argument).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F

from gem4d_lite.flow.path import target_velocity


def flow_matching_loss(
    predicted_velocity: torch.Tensor,
    x_data: torch.Tensor,
    noise: torch.Tensor,
    mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """Mean squared error between the predicted and the target velocity ``noise - x_data``.

    Args:
        predicted_velocity: (B, ...) model output, e.g. (B, N, C) tokens.
        x_data: (B, ...) clean samples, same shape.
        noise: (B, ...) the noise used to build x_t, same shape.
        mask: optional weights over the LEADING dims of the inputs, e.g. (B, N) for
            (B, N, C) tokens; bool or float >= 0 (1/True = counted, 0/False = ignored),
            e.g. the masked geometry tokens. Each masked entry's trailing elements are
            averaged, so the result is the MSE over the selected entries only.

    Returns:
        Scalar tensor (differentiable w.r.t. ``predicted_velocity``).
    """
    target = target_velocity(x_data, noise)
    if not isinstance(predicted_velocity, torch.Tensor) or predicted_velocity.shape != target.shape:
        got = tuple(predicted_velocity.shape) if isinstance(predicted_velocity, torch.Tensor) else type(predicted_velocity).__name__
        raise ValueError(
            f"predicted_velocity must have the shape of x_data {tuple(target.shape)}, got {got}"
        )
    sq = (predicted_velocity - target) ** 2
    if mask is None:
        return sq.mean()
    if not isinstance(mask, torch.Tensor):
        raise TypeError(f"mask must be a torch.Tensor, got {type(mask).__name__}")
    if mask.ndim < 1 or mask.ndim > sq.ndim or tuple(mask.shape) != tuple(sq.shape[: mask.ndim]):
        raise ValueError(
            f"mask must match the leading dims of x_data {tuple(sq.shape)}, got {tuple(mask.shape)}"
        )
    w = mask.to(sq.dtype)
    if not torch.isfinite(w).all() or (w < 0).any():
        raise ValueError("mask must be finite and >= 0")
    total = w.sum()
    if total <= 0:
        raise ValueError("mask selects no entries (all zero/False); the loss would be undefined")
    per_entry = sq.reshape(tuple(mask.shape) + (-1,)).mean(dim=-1)
    return (per_entry * w).sum() / total


def negative_cosine_alignment(projected: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """REPA's alignment loss: mean over tokens of ``-cos(projected_token, target_token)``.

    Each token is L2-normalized over its CHANNELS (the last dim), never over tokens
    (the Geometry Forcing release normalized the wrong axis; REFERENCES.md). The loss
    lies in [-1, 1] and is -1 at perfect alignment, so a negative total loss is expected.
    An all-zero token normalizes to zero and contributes 0.

    Args:
        projected: (..., N, C) projected DiT tokens.
        target: (..., N, C) frozen encoder (teacher) tokens, same shape.

    Returns:
        Scalar tensor.
    """
    for name, x in (("projected", projected), ("target", target)):
        if not isinstance(x, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
        if x.ndim < 2:
            raise ValueError(f"{name} must have shape (..., N, C), got {tuple(x.shape)}")
    if projected.shape != target.shape:
        raise ValueError(
            f"projected and target must have the same shape, got {tuple(projected.shape)} "
            f"and {tuple(target.shape)}"
        )
    p = F.normalize(projected, dim=-1)
    q = F.normalize(target, dim=-1)
    return -(p * q).sum(dim=-1).mean()


def geometry_forcing_losses(projected: torch.Tensor, target: torch.Tensor,
                            scale_head: Callable[[torch.Tensor], torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """Geometry Forcing's two alignment terms: ``(angular, scale)``, both scalars.

    - angular: :func:`negative_cosine_alignment` of ``projected`` and ``target`` (each token
      L2-normalized over its CHANNELS);
    - scale: MSE between ``scale_head(projected normalized over its channels)`` and the
      UNNORMALIZED ``target``, so the per-token magnitudes that the cosine discards are learned too.

    The released code (CIntellifusion/GeometryForcing, issue #4) normalizes the projection over the
    token (spatial) axis before its scale head; here every normalization is over the last dim.

    Args:
        projected: (..., N, C) projected DiT tokens.
        target: (..., N, C) teacher tokens, same shape.
        scale_head: maps (..., N, C) normalized tokens to (..., N, C) (a small MLP).
    """
    angular = negative_cosine_alignment(projected, target)
    predicted = scale_head(F.normalize(projected, dim=-1))
    if predicted.shape != target.shape:
        raise ValueError(f"scale_head must return the target's shape {tuple(target.shape)}, "
                         f"got {tuple(predicted.shape)}")
    return angular, F.mse_loss(predicted, target)
