"""Video-quality metrics: PSNR, SSIM (Wang et al.) and the Frechet distance behind FVD.

References matched:

- PSNR: 10 log10(data_range^2 / MSE), in dB, with the data range given explicitly (1.0 for
  images in [0, 1], 255 for uint8); never guessed from the data. Values outside
  [0, data_range] raise ValueError (a [0, 255] image graded with data_range=1.0 would
  otherwise give a meaningless number).
- SSIM: Wang, Bovik, Sheikh, Simoncelli (2004), "Image quality assessment: from error visibility
  to structural similarity". Gaussian window of 11 taps with sigma 1.5, K1 = 0.01, K2 = 0.03,
  C1 = (K1 L)^2, C2 = (K2 L)^2 with L the explicit data range, population (not sample)
  covariances. Numerically identical to `skimage.metrics.structural_similarity(...,
  gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=L)`: the local
  statistics are Gaussian-filtered (scipy.ndimage, truncate 3.5 -> 11 taps, reflect border) and
  the SSIM map is averaged over the valid region only (a 5-pixel border is dropped, so the
  border mode never affects the value). Colour images: mean over channels.
- Frechet distance: ||mu1 - mu2||^2 + Tr(S1 + S2 - 2 sqrtm(S1 S2)) between Gaussians fitted to
  two feature sets (the FID / FVD formula), computed as pytorch-fid does: if sqrtm(S1 S2) is
  not finite, eps * I is added to both covariances; a complex result whose diagonal has an
  imaginary part above 1e-3 raises; otherwise the real part is kept. The features (I3D for FVD)
  come from elsewhere; this module only computes the distance.

All functions take numpy arrays (anything `np.asarray` accepts), compute in float64, and return
plain Python floats. Shape mismatches and NaN / inf inputs raise ValueError naming the problem.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.ndimage import gaussian_filter

SSIM_SIGMA = 1.5
SSIM_TRUNCATE = 3.5  # scikit-image's value: radius int(3.5 * 1.5 + 0.5) = 5 -> 11 taps
SSIM_WIN_SIZE = 11
SSIM_K1 = 0.01
SSIM_K2 = 0.03
FRECHET_IMAG_TOL = 1e-3  # pytorch-fid's tolerance on the imaginary part of sqrtm's diagonal


# ---------------------------------------------------------------------------------------------
# input checks


def _pair(pred, target) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if pred.shape != target.shape:
        raise ValueError(f"shape mismatch: pred {pred.shape} vs target {target.shape}")
    if pred.size == 0:
        raise ValueError("empty input: pred and target have no elements")
    for name, a in (("pred", pred), ("target", target)):
        if np.isnan(a).any():
            raise ValueError(f"{name} contains NaN")
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains inf")
    return pred, target


RANGE_TOLERANCE = 1e-6  # relative slack on [0, data_range], for values rounded on the way in


def _within_range(a: np.ndarray, name: str, r: float) -> None:
    """ValueError when `a` has values outside [0, r] (beyond a relative RANGE_TOLERANCE)."""
    low, high = float(a.min()), float(a.max())
    slack = RANGE_TOLERANCE * r
    if low < -slack or high > r + slack:
        raise ValueError(f"{name} has values outside [0, data_range={r:g}] (min {low:g}, max {high:g}); "
                         f"pass the data_range of its units (1.0 for [0, 1], 255 for uint8)")


def _data_range(data_range) -> float:
    r = float(data_range)
    if not np.isfinite(r) or r <= 0:
        raise ValueError(f"data_range must be a positive finite number, got {data_range!r}")
    return r


# ---------------------------------------------------------------------------------------------
# PSNR


def psnr(pred, target, data_range: float, reduction: str = "clip") -> float:
    """Peak signal-to-noise ratio in dB: 10 log10(data_range^2 / MSE).

    Args:
        pred, target: arrays of the same shape, any layout, e.g. an image (H, W[, C]) or a clip
            (T, H, W[, C]); values in [0, data_range].
        data_range: peak-to-peak range of the signal (1.0 for [0, 1] images, 255 for uint8).
            Explicit on purpose; it is never inferred from the data.
        reduction: "clip" (default): one MSE pooled over all elements, one PSNR.
            "frame_mean": axis 0 is frames; a PSNR per frame, then their mean (the usual video
            generation convention; it weights good frames more than pooling does).
    Returns:
        PSNR in dB as a float; +inf when the (pooled, or any per-frame) error is exactly zero.
    Raises:
        ValueError on shape mismatch, NaN / inf, a bad data_range, or values outside [0, data_range].
    """
    pred, target = _pair(pred, target)
    r = _data_range(data_range)
    _within_range(pred, "pred", r)
    _within_range(target, "target", r)
    err2 = (pred - target) ** 2
    if reduction == "clip":
        mse = np.array([err2.mean()])
    elif reduction == "frame_mean":
        if pred.ndim < 2:
            raise ValueError(f"reduction='frame_mean' needs a frame axis 0 and at least 2 dims, got {pred.shape}")
        mse = err2.reshape(err2.shape[0], -1).mean(axis=1)
    else:
        raise ValueError(f"reduction must be 'clip' or 'frame_mean', got {reduction!r}")
    with np.errstate(divide="ignore"):
        per = 10.0 * np.log10(r * r / mse)
    return float(per.mean())


# ---------------------------------------------------------------------------------------------
# SSIM


def _ssim_gray(x: np.ndarray, y: np.ndarray, r: float) -> float:
    """Mean SSIM of two 2-D float64 images over the valid region (scikit-image's crop)."""

    def filt(a):
        return gaussian_filter(a, sigma=SSIM_SIGMA, truncate=SSIM_TRUNCATE, mode="reflect")

    ux, uy = filt(x), filt(y)
    uxx, uyy, uxy = filt(x * x), filt(y * y), filt(x * y)
    vx = uxx - ux * ux  # population covariances (use_sample_covariance=False)
    vy = uyy - uy * uy
    vxy = uxy - ux * uy
    c1 = (SSIM_K1 * r) ** 2
    c2 = (SSIM_K2 * r) ** 2
    s = ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))
    pad = (SSIM_WIN_SIZE - 1) // 2
    return float(s[pad:-pad, pad:-pad].mean(dtype=np.float64))


def ssim(pred, target, data_range: float) -> float:
    """Mean structural similarity (Wang et al. 2004 settings), in [-1, 1], 1 for identical inputs.

    Args:
        pred, target: same shape, one of
            (H, W)        grey image;
            (H, W, C)     colour image, channels last: mean of the per-channel SSIMs;
            (T, H, W, C)  clip: mean over frames of the per-frame SSIM (grey clips: C = 1).
            H and W must be at least 11 (the window).
        data_range: peak-to-peak range (1.0 for [0, 1], 255 for uint8); sets C1 and C2.
    Returns:
        float. Equal to skimage.metrics.structural_similarity(pred, target, data_range=...,
        gaussian_weights=True, sigma=1.5, use_sample_covariance=False[, channel_axis=-1]).
    """
    pred, target = _pair(pred, target)
    r = _data_range(data_range)
    if pred.ndim == 2:
        pred, target = pred[None, ..., None], target[None, ..., None]
    elif pred.ndim == 3:
        pred, target = pred[None], target[None]
    elif pred.ndim != 4:
        raise ValueError(f"ssim expects (H, W), (H, W, C) or (T, H, W, C), got shape {pred.shape}")
    T, H, W, C = pred.shape
    if H < SSIM_WIN_SIZE or W < SSIM_WIN_SIZE:
        raise ValueError(f"image is {H} x {W}; SSIM needs at least {SSIM_WIN_SIZE} x {SSIM_WIN_SIZE}")
    frames = [np.mean([_ssim_gray(pred[t, ..., c], target[t, ..., c], r) for c in range(C)]) for t in range(T)]
    return float(np.mean(frames))


# ---------------------------------------------------------------------------------------------
# Frechet distance (FID / FVD)


def _features(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"{name} must have shape (N, D), got {a.shape}")
    if a.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 rows to estimate a covariance, got {a.shape[0]}")
    if np.isnan(a).any():
        raise ValueError(f"{name} contains NaN")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} contains inf")
    return a


def frechet_distance_from_stats(mu1, sigma1, mu2, sigma2, eps: float = 1e-6) -> float:
    """Frechet distance between N(mu1, sigma1) and N(mu2, sigma2), pytorch-fid's procedure.

    Args:
        mu1, mu2: (D,) means. sigma1, sigma2: (D, D) covariances (same feature units).
        eps: added as eps * I to both covariances only when sqrtm(sigma1 sigma2) is not finite.
    Returns:
        ||mu1 - mu2||^2 + Tr(sigma1) + Tr(sigma2) - 2 Tr(sqrtm(sigma1 sigma2)), in squared
        feature units. May be a tiny negative number (rounding) for identical statistics.
    Raises:
        ValueError on shape mismatch, non-finite inputs, or when sqrtm's diagonal has an imaginary
        part larger than 1e-3 (e.g. covariances that are not positive semi-definite).
    """
    mu1, mu2 = np.atleast_1d(np.asarray(mu1, np.float64)), np.atleast_1d(np.asarray(mu2, np.float64))
    sigma1, sigma2 = np.atleast_2d(np.asarray(sigma1, np.float64)), np.atleast_2d(np.asarray(sigma2, np.float64))
    D = mu1.shape[0]
    if mu1.shape != (D,) or mu2.shape != (D,):
        raise ValueError(f"mean shape mismatch: {mu1.shape} vs {mu2.shape}")
    if sigma1.shape != (D, D) or sigma2.shape != (D, D):
        raise ValueError(f"covariance shapes {sigma1.shape}, {sigma2.shape} do not match D = {D}")
    for name, a in (("mu1", mu1), ("mu2", mu2), ("sigma1", sigma1), ("sigma2", sigma2)):
        if not np.isfinite(a).all():
            raise ValueError(f"{name} contains NaN or inf")
    diff = mu1 - mu2
    covmean = scipy.linalg.sqrtm(sigma1 @ sigma2)
    if not np.isfinite(covmean).all():
        offset = np.eye(D) * eps
        covmean = scipy.linalg.sqrtm((sigma1 + offset) @ (sigma2 + offset))
        if not np.isfinite(covmean).all():
            raise ValueError("sqrtm(sigma1 sigma2) is not finite even after adding eps * I")
    if np.iscomplexobj(covmean):
        max_imag = float(np.max(np.abs(np.diagonal(covmean).imag)))
        if max_imag > FRECHET_IMAG_TOL:
            raise ValueError(
                f"sqrtm(sigma1 sigma2) has an imaginary component {max_imag:.3g} > {FRECHET_IMAG_TOL} "
                "(covariances not positive semi-definite?)"
            )
        covmean = covmean.real
    return float(diff @ diff + np.trace(sigma1) + np.trace(sigma2) - 2.0 * np.trace(covmean))


def frechet_distance(features_a, features_b, eps: float = 1e-6) -> float:
    """Frechet distance between Gaussians fitted to two feature sets (the FID / FVD distance).

    Args:
        features_a: (N, D) one feature vector per sample (per video for FVD).
        features_b: (M, D) same D. Means are the row means; covariances `np.cov(rowvar=False)`
            (unbiased, ddof = 1), as pytorch-fid.
        eps: see `frechet_distance_from_stats`.
    Returns:
        float, in squared feature units; symmetric in a and b; 0 for identical sets.

    Caution: the plug-in estimate is biased upwards at small N (and M), and the bias depends on
    N and D, so values are only comparable at equal sample counts: every row of a results table
    must use the same N (and the same feature extractor). With N <= D the sample covariance is
    singular, which is exactly when the eps * I fallback kicks in.
    """
    a = _features(features_a, "features_a")
    b = _features(features_b, "features_b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"feature dimension mismatch: features_a has D = {a.shape[1]}, features_b D = {b.shape[1]}")
    return frechet_distance_from_stats(
        a.mean(axis=0), np.cov(a, rowvar=False), b.mean(axis=0), np.cov(b, rowvar=False), eps=eps
    )
