"""Narrower storage of checkpoint weights: float16, or int8 rows with one float32 scale per row.

``"int8"``: every weight matrix of at least :data:`INT8_MIN_NUMEL` elements as int8 with one
float32 scale per output row (symmetric, ``w ~= q * scale``, ``|w - q * scale| <= scale / 2``),
stored under ``name + SCALE_SUFFIX``; the rest as float16. :mod:`gem4d_lite.checkpoints.io`
writes and reads them.
"""

from __future__ import annotations

import torch

PRECISIONS = {"float32": "as trained", "float16": "float16", "int8": "int8 rows + float16"}
SCALE_SUFFIX = ".int8_row_scale"  # key of the per-row scales of an int8-stored tensor
INT8_MIN_NUMEL = 1024  # smaller tensors (biases, norms, embeddings of a few rows) stay float16


def quantize_rows(weight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Symmetric per-row int8: (R, ...) float -> (q int8 (R, ...) in [-127, 127], scale float32 (R,)).

    ``scale = max |row| / 127``, so every row uses the full int8 range and ``q * scale`` is within
    ``scale / 2`` of the weight.
    """
    rows = weight.detach().reshape(weight.shape[0], -1).float()
    scale = rows.abs().amax(dim=1).clamp_min(1e-12) / 127
    q = torch.round(rows / scale[:, None]).clamp(-127, 127).to(torch.int8)
    return q.reshape(weight.shape), scale


def dequantize_rows(q: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`quantize_rows`: int8 (R, ...) and float32 (R,) -> float32 (R, ...)."""
    return (q.reshape(q.shape[0], -1).float() * scale[:, None]).reshape(q.shape)


def narrowed(tensors: dict[str, torch.Tensor], precision: str) -> dict[str, torch.Tensor]:
    """The tensors as stored under ``precision`` (integer tensors are never changed)."""
    if precision == "float32":
        return tensors
    out = {}
    for name, t in tensors.items():
        if not t.is_floating_point():
            out[name] = t
        elif precision == "int8" and t.dim() >= 2 and t.numel() >= INT8_MIN_NUMEL:
            out[name], out[name + SCALE_SUFFIX] = quantize_rows(t)
        else:
            out[name] = t.half()
    return out
