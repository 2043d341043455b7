"""Pinhole camera in the OpenCV convention (x right, y down, z forward).

Pixels are (u, v) = (column, row) with pixel centers at integer coordinates and the
origin at the top-left pixel center, so the principal point of a W x H image is
((W - 1) / 2, (H - 1) / 2). Depth is the z coordinate in the camera frame, in meters.
Functions accept numpy arrays or torch tensors and return the same kind.
"""

from __future__ import annotations

import math
from typing import Union

import numpy as np
import torch

Array = Union[np.ndarray, torch.Tensor]


def intrinsics_from_fov(width: int, height: int, fov_y_deg: float) -> np.ndarray:
    """Intrinsics K (3, 3) of a camera with square pixels and vertical field of view in degrees."""
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got width={width}, height={height}")
    if not 0.0 < fov_y_deg < 180.0:
        raise ValueError(f"fov_y_deg must lie in (0, 180), got {fov_y_deg}")
    f = 0.5 * height / math.tan(0.5 * math.radians(fov_y_deg))
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def transform_points(A_T_B: Array, points_B: Array) -> Array:
    """Apply the pose A_T_B (..., 4, 4) to points (..., N, 3) given in frame B; returns frame-A points."""
    R = A_T_B[..., :3, :3]
    t = A_T_B[..., :3, 3]
    R_T = R.transpose(-1, -2) if isinstance(R, torch.Tensor) else np.swapaxes(R, -1, -2)
    return points_B @ R_T + t[..., None, :]


def project(points_cam: Array, K: Array) -> tuple[Array, Array]:
    """Project camera-frame points (..., 3) to pixels (..., 2) and their depth (...,) in meters.

    Points at or behind the camera (z <= 0) give non-finite pixels; callers mask them with depth.
    """
    z = points_cam[..., 2]
    x = points_cam[..., 0] / z
    y = points_cam[..., 1] / z
    u = K[0, 0] * x + K[0, 1] * y + K[0, 2]
    v = K[1, 1] * y + K[1, 2]
    uv = torch.stack([u, v], -1) if isinstance(points_cam, torch.Tensor) else np.stack([u, v], -1)
    return uv, z


def unproject(uv: Array, depth: Array, K: Array) -> Array:
    """Back-project pixels (..., 2) with z-depth (...,) in meters to camera-frame points (..., 3)."""
    y = (uv[..., 1] - K[1, 2]) / K[1, 1]
    x = (uv[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    stack = torch.stack if isinstance(uv, torch.Tensor) else np.stack
    return stack([x * depth, y * depth, depth], -1)


def pixel_grid(height: int, width: int) -> np.ndarray:
    """(H, W, 2) float64 array of pixel-center coordinates (u, v)."""
    v, u = np.meshgrid(np.arange(height, dtype=np.float64), np.arange(width, dtype=np.float64), indexing="ij")
    return np.stack([u, v], -1)


def depth_to_points(depth: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray | None = None) -> np.ndarray:
    """Back-project a depth map (H, W) to an (H, W, 3) point map: camera frame, or world frame if a pose is given."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {depth.shape}")
    points = unproject(pixel_grid(*depth.shape), depth.astype(np.float64), np.asarray(K, dtype=np.float64))
    if world_T_cam is not None:
        points = transform_points(np.asarray(world_T_cam, dtype=np.float64), points.reshape(-1, 3)).reshape(points.shape)
    return points


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """world_T_cam (4, 4) of an OpenCV camera at `eye` looking at `target` with image-up roughly along `up`."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    norm = np.linalg.norm(z)
    if norm < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z = z / norm
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to up")
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return pose
