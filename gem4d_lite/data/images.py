"""Frames between the world's uint8 images and the models' float tensors in [-1, 1]."""

from __future__ import annotations

import numpy as np
import torch


def to_model_images(rgb: np.ndarray | torch.Tensor) -> torch.Tensor:
    """uint8 (..., H, W, 3) -> float32 (..., 3, H, W) in [-1, 1] (docs/design.md §4 Conventions)."""
    x = torch.as_tensor(np.asarray(rgb)) if not isinstance(rgb, torch.Tensor) else rgb
    if x.dtype != torch.uint8 or x.shape[-1] != 3:
        raise ValueError(f"rgb must be uint8 (..., H, W, 3), got {x.dtype} {tuple(x.shape)}")
    return x.movedim(-1, -3).float().div(127.5).sub(1.0)


def to_uint8_images(images: torch.Tensor) -> np.ndarray:
    """float (..., 3, H, W) in [-1, 1] -> uint8 (..., H, W, 3)."""
    x = images.detach().clamp(-1, 1).add(1).mul(127.5).round().to(torch.uint8)
    return x.movedim(-3, -1).cpu().numpy()

