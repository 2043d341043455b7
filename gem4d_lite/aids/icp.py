"""Batched rigid registration: Kabsch and ICP (point-to-plane or point-to-point) over many poses at once,
and the registration scores as Open3D reports them. Used by the EE registration (aids.ee_pose).
"""

from __future__ import annotations

import numpy as np


def batched_kabsch(src: np.ndarray, dst: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """dst_T_src (H, 4, 4) for H problems: src (M, 3) or (H, M, 3), dst (H, M, 3), weights (H, M) >= 0.

    Same math as `geometry.registration.kabsch`, vectorized over H. A problem whose weights sum
    to zero keeps the identity.
    """
    src = np.broadcast_to(src, dst.shape)
    total = weights.sum(axis=1, keepdims=True)
    w = (weights / np.maximum(total, 1e-12))[..., None]  # (H, M, 1)
    mu_src = (w * src).sum(axis=1)
    mu_dst = (w * dst).sum(axis=1)
    cov = np.swapaxes(w * (src - mu_src[:, None]), 1, 2) @ (dst - mu_dst[:, None])  # (H, 3, 3)
    U, _, Vt = np.linalg.svd(cov)
    V, Ut = np.swapaxes(Vt, 1, 2), np.swapaxes(U, 1, 2)
    V[:, :, 2] *= np.where(np.linalg.det(V @ Ut) < 0, -1.0, 1.0)[:, None]  # no reflections
    R = V @ Ut
    t = mu_dst - (R @ mu_src[..., None])[..., 0]
    T = np.tile(np.eye(4), (len(dst), 1, 1))
    good = total[:, 0] > 0
    T[good, :3, :3], T[good, :3, 3] = R[good], t[good]
    return T


def apply_poses(poses: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (M, 3) moved by each of H poses (H, 4, 4): (H, M, 3)."""
    return points @ np.swapaxes(poses[:, :3, :3], 1, 2) + poses[:, None, :3, 3]


def _rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices (H, 3, 3) of rotation vectors (H, 3) (a lean, batched `se3.so3_exp` for the ICP loop)."""
    theta = np.sqrt((rotvec**2).sum(axis=-1))[:, None, None]
    x, y, z = rotvec[:, 0], rotvec[:, 1], rotvec[:, 2]
    zero = np.zeros_like(x)
    W = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], -1).reshape(-1, 3, 3)
    safe = np.maximum(theta, 1e-12)
    A = np.where(theta < 1e-6, 1.0, np.sin(safe) / safe)
    B = np.where(theta < 1e-6, 0.5, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + A * W + B * (W @ W)


def point_to_plane_step(query: np.ndarray, nn: np.ndarray, normals: np.ndarray, weights: np.ndarray,
                        damping: float = 1e-9) -> np.ndarray:
    """Small motions (H, 4, 4) that best move query points (H, M, 3) onto the tangent planes of their
    nearest model points nn (H, M, 3) with normals (H, M, 3): the linearized point-to-plane problem

        min_{w, v} sum_i weights_i ((q_i + w x q_i + v - nn_i) . n_i)^2

    solved as 6x6 normal equations per pose, damped so that a direction the points cannot pin
    down (sliding along a single plane) stays put; the rotation is exp(w).
    """
    residual = np.einsum("hmi,hmi->hm", query - nn, normals)
    q, n = query, normals
    A = np.empty(query.shape[:-1] + (6,))  # rows [q x n, n]
    A[..., 0] = q[..., 1] * n[..., 2] - q[..., 2] * n[..., 1]
    A[..., 1] = q[..., 2] * n[..., 0] - q[..., 0] * n[..., 2]
    A[..., 2] = q[..., 0] * n[..., 1] - q[..., 1] * n[..., 0]
    A[..., 3:] = n
    AwT = np.swapaxes(A * weights[..., None], 1, 2)  # (H, 6, M)
    lhs = AwT @ A + damping * np.eye(6)
    delta = np.linalg.solve(lhs, -(AwT @ residual[..., None]))[..., 0]
    step = np.zeros((len(delta), 4, 4))
    step[:, :3, :3], step[:, :3, 3], step[:, 3, 3] = _rodrigues(delta[:, :3]), delta[:, 3:], 1.0
    return step


def icp(points: np.ndarray, ee_T_world: np.ndarray, lookup, trims: np.ndarray,
        method: str = "point_to_plane") -> np.ndarray:
    """ICP of observed world points (M, 3) onto the model, for H poses at once.

    ee_T_world: (H, 4, 4) start poses (model frame <- world). lookup(query (H, M, 3)) returns the
    nearest model points, their normals and the distances. trims (I,): per iteration,
    correspondences farther than this (meters) get weight 0 (all are kept where fewer than 3
    would remain). method: "point_to_plane" (Gauss-Newton step on the tangent planes; converges
    in a few iterations on the gripper's flat faces) or "point_to_point" (Kabsch on the
    correspondences). Returns (H, 4, 4).
    """
    if method not in ("point_to_plane", "point_to_point"):
        raise ValueError(f"unknown ICP method {method!r}")
    for trim in trims:
        query = apply_poses(ee_T_world, points)
        nn, normals, dist = lookup(query)
        weights = (dist < trim).astype(np.float64)
        weights[weights.sum(axis=1) < 3] = 1.0
        if method == "point_to_plane":
            ee_T_world = point_to_plane_step(query, nn, normals, weights) @ ee_T_world
        else:
            ee_T_world = batched_kabsch(points, nn, weights)
    return ee_T_world


def registration_scores(distances: np.ndarray, inlier_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Fitness (H,) and inlier RMSE (H,) from point-to-model distances (H, M), as Open3D reports them.

    fitness = inliers / points; RMSE over the inliers (distance < inlier_distance); with no
    inlier the RMSE is reported as inlier_distance (Open3D reports 0, which would read as perfect).
    """
    inlier = distances < inlier_distance
    count = inlier.sum(axis=1)
    rmse = np.sqrt(np.where(inlier, distances**2, 0.0).sum(axis=1) / np.maximum(count, 1))
    return inlier.mean(axis=1), np.where(count > 0, rmse, inlier_distance)
