"""Depth-estimation metrics: AbsRel and delta_k, with optional alignment for relative depth.

References (monodepth2 `compute_errors`, Depth-Anything-V2, Marigold):
    AbsRel  = mean |d - d*| / d*
    delta_k = mean( max(d / d*, d* / d) < 1.25^k ),  k = 1, 2
over valid pixels, d the (aligned) prediction and d* the ground truth, both in the same depth
units (metres for metric depth). Relative-depth models are aligned first:
    "median": d <- d * median(d*) / median(d)        (monodepth2's median scaling)
    "lstsq":  d <- s d + t, (s, t) = argmin sum (s d + t - d*)^2   (Marigold's scale + shift)
both fitted on the valid pixels only. The default, "none", scores metric depth as is.

Values are fractions (AbsRel >= 0, deltas in [0, 1]); tables print them as is or x100.
"""

from __future__ import annotations

import numpy as np

ALIGN_MODES = ("none", "median", "lstsq")
DELTA_BASE = 1.25


def align_depth(pred: np.ndarray, target: np.ndarray, align: str) -> np.ndarray:
    """Align 1-D arrays of valid-pixel depths `pred` to `target`; returns the aligned pred."""
    if align == "none":
        return pred
    if align == "median":
        med = np.median(pred)
        if med == 0:
            raise ValueError("median alignment impossible: median of the predicted depth is 0")
        return pred * (np.median(target) / med)
    if align == "lstsq":
        A = np.stack([pred, np.ones_like(pred)], axis=1)
        (s, t), *_ = np.linalg.lstsq(A, target, rcond=None)
        return s * pred + t
    raise ValueError(f"align must be one of {ALIGN_MODES}, got {align!r}")


def depth_metrics(pred, target, valid=None, align: str = "none") -> dict[str, float]:
    """AbsRel, delta_1 and delta_2 of a depth map.

    Args:
        pred: predicted depth, any shape (e.g. (H, W) or (T, H, W)), same units as target
            (for align="none"); for relative depth any positive scale.
        target: ground-truth depth, same shape. Pixels with target <= 0 or non-finite are
            invalid (missing ground truth) and always ignored.
        valid: optional bool mask of the same shape; ANDed with the target-based mask above.
        align: "none" (metric depth, default), "median" or "lstsq" (see module docstring),
            fitted on the valid pixels.
    Returns:
        {"abs_rel": float, "delta_1": float, "delta_2": float}. A valid pixel whose (aligned)
        prediction is <= 0 counts as a delta failure (the ratio is taken as +inf) and
        contributes |d - d*| / d* to AbsRel.
    Raises:
        ValueError on shape mismatch, a non-bool `valid`, NaN / inf predictions at valid pixels,
        no valid pixels, or an unknown `align`.
    """
    pred = np.asarray(pred, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if pred.shape != target.shape:
        raise ValueError(f"shape mismatch: pred {pred.shape} vs target {target.shape}")
    if align not in ALIGN_MODES:
        raise ValueError(f"align must be one of {ALIGN_MODES}, got {align!r}")
    with np.errstate(invalid="ignore"):
        mask = np.isfinite(target) & (target > 0)
    if valid is not None:
        valid = np.asarray(valid)
        if valid.shape != target.shape:
            raise ValueError(f"shape mismatch: valid {valid.shape} vs target {target.shape}")
        if valid.dtype != bool:
            raise ValueError(f"valid must be a bool mask, got dtype {valid.dtype}")
        mask &= valid
    if not mask.any():
        raise ValueError("no valid pixels (target > 0, finite, and inside `valid`)")
    d, t = pred[mask], target[mask]
    if np.isnan(d).any():
        raise ValueError("pred contains NaN at valid pixels")
    if not np.isfinite(d).all():
        raise ValueError("pred contains inf at valid pixels")
    d = align_depth(d, t, align)
    abs_rel = np.mean(np.abs(d - t) / t)
    pos = d > 0
    ratio = np.full_like(d, np.inf)
    ratio[pos] = np.maximum(d[pos] / t[pos], t[pos] / d[pos])
    return {
        "abs_rel": float(abs_rel),
        "delta_1": float(np.mean(ratio < DELTA_BASE)),
        "delta_2": float(np.mean(ratio < DELTA_BASE**2)),
    }
