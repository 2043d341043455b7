"""Rigid registration of 3D point sets: Kabsch (weighted) and a RANSAC wrapper.

`kabsch(src, dst)` returns the rotation R and translation t minimizing
sum_i w_i ||R src_i + t - dst_i||^2 (Kabsch / Umeyama without scale): center both sets,
SVD of the weighted cross-covariance, flip the last singular vector when det < 0,
t = mean_dst - R mean_src.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.geometry.se3 import make_pose


def kabsch(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """dst_T_src (4, 4) best aligning corresponding points src (N, 3) onto dst (N, 3); N >= 3."""
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"src and dst must both be (N, 3), got {src.shape} and {dst.shape}")
    if len(src) < 3:
        raise ValueError(f"kabsch needs at least 3 point pairs, got {len(src)}")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(src),) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError("weights must be (N,) non-negative with a positive sum")
    w = w / w.sum()
    mu_src, mu_dst = w @ src, w @ dst
    H = (src - mu_src).T @ (w[:, None] * (dst - mu_dst))  # 3x3 cross-covariance
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d if d != 0 else 1.0]) @ U.T
    return make_pose(R, mu_dst - R @ mu_src)


def ransac_rigid(src: np.ndarray, dst: np.ndarray, inlier_distance: float, rng: np.random.Generator,
                 iterations: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Robust dst_T_src from correspondences with outliers: returns (pose (4, 4), inlier mask (N,)).

    Samples 3 pairs per iteration, keeps the hypothesis with most pairs within `inlier_distance`
    (meters), then refits Kabsch on its inliers.
    """
    src, dst = np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64)
    n = len(src)
    if n < 3:
        raise ValueError(f"ransac_rigid needs at least 3 point pairs, got {n}")
    best = np.zeros(n, dtype=bool)
    for _ in range(iterations):
        pick = rng.choice(n, size=3, replace=False)
        try:
            pose = kabsch(src[pick], dst[pick])
        except np.linalg.LinAlgError:
            continue
        residual = np.linalg.norm(src @ pose[:3, :3].T + pose[:3, 3] - dst, axis=1)
        inliers = residual < inlier_distance
        if inliers.sum() > best.sum():
            best = inliers
    if best.sum() < 3:
        best = np.ones(n, dtype=bool)
    pose = kabsch(src[best], dst[best])
    residual = np.linalg.norm(src @ pose[:3, :3].T + pose[:3, 3] - dst, axis=1)
    return pose, residual < inlier_distance
