"""Fit a known object shape to its mask: the depth-free pose of a block or a target disk on the table.

A single estimated depth map at 64x64 is too smooth to measure a 5 cm block (its cloud comes out
1-3 cm too wide and its top 1-4 cm too low; see results/aids_depth_diagnosis.json), but the mask,
from color, is sharp, the first camera is calibrated and every object stands on the table (z = 0).
So the kit fits the object's known shape to its silhouette instead of trusting the cloud:

- a block is a cube of side `ShapeConfig.block_size` at (x, y, yaw), a disk a flat cylinder of
  radius `disk_radius` at (x, y); each shape is a union of convex polygons in the world (a cube's
  six faces, a disk's top), projected with K and world_T_cam;
- a pixel's soft coverage is sigmoid(signed distance of its center to the polygon / softness),
  the union the maximum over polygons; the cost is the mean squared difference between coverage
  and the mask over a window around the mask, pixels hidden by an occluder (the gripper) left out;
- search: a grid over (x, y[, yaw]) around the ray-plane intersection of the mask's centroid,
  then Nelder-Mead from the best few. `mismatch` (the cost per mask pixel) is the fit's own
  confidence: 0 is a perfect silhouette.

Units: meters, radians, pixels. Nothing here reads depth: that is the point.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import minimize

from gem4d_lite.aids.config import ShapeConfig
from gem4d_lite.geometry.camera import project, transform_points
from gem4d_lite.geometry.se3 import invert_pose


@dataclass
class ShapeFit:
    """A fitted shape: kind ("block" or "disk"), x, y (m), yaw (rad), and the silhouette mismatch.

    mismatch = sum over the window of (coverage - mask)^2 / mask pixels: ~0.1-0.3 for a good fit
    at 64x64 (the soft edges), above ~0.5 when the shape does not explain the mask.
    """

    kind: str
    x: float
    y: float
    yaw: float
    mismatch: float

    @property
    def center(self) -> np.ndarray:
        return np.array([self.x, self.y])


def shape_polygons(kind: str, params: np.ndarray, config: ShapeConfig) -> np.ndarray:
    """World polygons (N, P, V, 3) of shapes at params (N, 3) = (x, y, yaw): a cube's 6 faces or a disk's top."""
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    x, y, yaw = params[:, 0], params[:, 1], params[:, 2]
    if kind == "block":
        h = config.block_size / 2
        corners = np.array([[sx, sy, sz] for sz in (0, 1) for sy in (-1, 1) for sx in (-1, 1)], dtype=np.float64)
        faces = np.array([[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]])
        local = corners * [h, h, 2 * h]  # (8, 3), z from 0 to the block's height
        local = local[faces]  # (6, 4, 3)
    elif kind == "disk":
        angles = np.linspace(0, 2 * np.pi, config.disk_sections, endpoint=False)
        ring = np.stack([config.disk_radius * np.cos(angles), config.disk_radius * np.sin(angles),
                         np.full_like(angles, config.disk_height)], -1)
        local = ring[None]  # (1, V, 3)
    else:
        raise ValueError(f"unknown shape kind {kind!r}; known: block, disk")
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros((len(params), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    world = np.einsum("nij,pvj->npvi", R, local)
    world[..., 0] += x[:, None, None]
    world[..., 1] += y[:, None, None]
    return world


def soft_coverage(polygons_uv: np.ndarray, pixels: np.ndarray, softness: float) -> np.ndarray:
    """Coverage (N, M) in [0, 1] of pixel centers (M, 2) by the union of convex pixel polygons (N, P, V, 2).

    A pixel's signed distance inside a polygon is the smallest, over its edges a -> b, of
    cross(b - a, pixel - a) / |b - a| (the polygon turned counter-clockwise first). Coordinates are taken as
    separate rows, so every pass over the (N, P, V, M) array is contiguous."""
    x0, y0 = polygons_uv[..., 0], polygons_uv[..., 1]  # (N, P, V) each edge's start a
    x1, y1 = np.roll(x0, -1, axis=2), np.roll(y0, -1, axis=2)  # its end b
    ex, ey = x1 - x0, y1 - y0
    area = 0.5 * (x0 * y1 - x1 * y0).sum(-1)  # (N, P) signed, the shoelace formula
    sign = np.where(area >= 0, 1.0, -1.0)[..., None, None]  # orient every polygon counter-clockwise
    length = np.maximum(np.sqrt(ex * ex + ey * ey), 1e-9)
    u, v = np.ascontiguousarray(pixels[:, 0]), np.ascontiguousarray(pixels[:, 1])
    cross = ex[..., None] * (v - y0[..., None])  # (N, P, V, M)
    cross -= ey[..., None] * (u - x0[..., None])
    cross *= sign
    cross /= length[..., None]
    inside = cross.min(axis=2)  # (N, P, M) signed px inside
    degenerate = np.abs(area) < 1e-6  # a face seen edge-on covers nothing
    inside[degenerate] = -np.inf
    return 1.0 / (1.0 + np.exp(-np.clip(inside.max(axis=1) / softness, -30, 30)))


@dataclass
class _Window:
    pixels: np.ndarray  # (M, 2) pixel centers (u, v) that count
    target: np.ndarray  # (M,) the mask there, 0 / 1
    area: float  # mask pixels


def _window(mask: np.ndarray, ignore: np.ndarray | None, margin: int) -> _Window:
    rows, cols = np.nonzero(mask)
    H, W = mask.shape
    r0, r1 = max(rows.min() - margin, 0), min(rows.max() + margin + 1, H)
    c0, c1 = max(cols.min() - margin, 0), min(cols.max() + margin + 1, W)
    vv, uu = np.mgrid[r0:r1, c0:c1]
    keep = np.ones(vv.shape, dtype=bool) if ignore is None else ~ignore[r0:r1, c0:c1] | mask[r0:r1, c0:c1]
    pixels = np.stack([uu[keep], vv[keep]], -1).astype(np.float64)
    return _Window(pixels, mask[r0:r1, c0:c1][keep].astype(np.float64), float(mask.sum()))


def silhouette_costs(kind: str, params: np.ndarray, window: _Window, K: np.ndarray, cam_T_world: np.ndarray,
                     config: ShapeConfig) -> np.ndarray:
    """Mismatch (N,) of shapes at params (N, 3) against the window's mask (see ShapeFit.mismatch), seen from
    cam_T_world (4, 4) with K (3, 3)."""
    polygons = shape_polygons(kind, params, config)  # (N, P, V, 3)
    cam = transform_points(cam_T_world, polygons.reshape(-1, 3))
    uv, _ = project(cam, K)
    uv = uv.reshape(polygons.shape[:-1] + (2,))
    out = np.empty(len(polygons))
    for i in range(0, len(polygons), 256):  # chunks keep the (N, P, V, M) array small
        cover = soft_coverage(uv[i:i + 256], window.pixels, config.softness)
        out[i:i + 256] = ((cover - window.target[None]) ** 2).sum(1) / max(window.area, 1.0)
    return out


def ray_on_plane(uv: np.ndarray, height: float, K: np.ndarray, world_T_cam: np.ndarray) -> np.ndarray:
    """World xy (2,) where the ray through pixel uv (2,) meets the plane z = height (m)."""
    direction_cam = np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
    direction = world_T_cam[:3, :3] @ direction_cam
    origin = world_T_cam[:3, 3]
    if abs(direction[2]) < 1e-9:
        raise ValueError("the ray is parallel to the table")
    s = (height - origin[2]) / direction[2]
    return (origin + s * direction)[:2]


def fit_shape(kind: str, mask: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray, config: ShapeConfig = ShapeConfig(),
              ignore: np.ndarray | None = None) -> ShapeFit:
    """Fit a block or a disk standing on the table to its mask (H, W) bool; `ignore` (H, W): occluded pixels.

    K (3, 3), world_T_cam (4, 4) of the mask's frame. Raises ValueError on an empty mask.
    """
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        raise ValueError("fit_shape needs a non-empty mask")
    K, world_T_cam = np.asarray(K, dtype=np.float64), np.asarray(world_T_cam, dtype=np.float64)
    window = _window(mask, None if ignore is None else cv2.dilate(ignore.astype(np.uint8), np.ones((3, 3))) > 0,
                     config.window_margin)
    rows, cols = np.nonzero(mask)
    height = config.block_size / 2 if kind == "block" else config.disk_height
    start = ray_on_plane(np.array([cols.mean(), rows.mean()]), height, K, world_T_cam)
    offsets = np.arange(-config.search_radius, config.search_radius + 1e-9, config.search_step)
    yaws = (np.arange(0, np.pi / 2, np.radians(config.yaw_step_deg)) if kind == "block" else np.zeros(1))
    dx, dy, dyaw = [a.ravel() for a in np.meshgrid(offsets, offsets, yaws, indexing="ij")]
    grid = np.stack([start[0] + dx, start[1] + dy, dyaw], -1)
    cam_T_world = invert_pose(world_T_cam)
    costs = silhouette_costs(kind, grid, window, K, cam_T_world, config)
    best = None
    for i in np.argsort(costs)[: config.refine_starts]:
        free = 3 if kind == "block" else 2

        def cost(p, base=grid[i]):
            full = np.concatenate([p, base[free:]])
            return float(silhouette_costs(kind, full[None], window, K, cam_T_world, config)[0])

        res = minimize(cost, grid[i][:free], method="Nelder-Mead",
                       options={"xatol": 2e-4, "fatol": 1e-4, "maxiter": config.refine_iterations,
                                "initial_simplex": _simplex(grid[i][:free], config)})
        if best is None or res.fun < best[1]:
            best = (np.concatenate([res.x, grid[i][free:]]), float(res.fun))
    params, mismatch = best
    yaw = float(np.mod(params[2], np.pi / 2)) if kind == "block" else 0.0
    return ShapeFit("block" if kind == "block" else "disk", float(params[0]), float(params[1]), yaw, mismatch)


def _simplex(x0: np.ndarray, config: ShapeConfig) -> np.ndarray:
    step = np.array([config.search_step / 2, config.search_step / 2, np.radians(config.yaw_step_deg) / 2])[: len(x0)]
    return np.vstack([x0, x0 + np.diag(step)])


def block_cloud(fit: ShapeFit, config: ShapeConfig = ShapeConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) and outward normals (N, 3) on the five exposed faces of the fitted cube (world, m)."""
    s, step = config.block_size, config.model_spacing
    g = np.arange(-s / 2 + step / 2, s / 2, step)
    a, b = [v.ravel() for v in np.meshgrid(g, g)]
    points, normals = [], []
    for axis, sign in ((0, -1), (0, 1), (1, -1), (1, 1), (2, 1)):
        p = np.zeros((len(a), 3))
        others = [i for i in range(3) if i != axis]
        p[:, others[0]], p[:, others[1]], p[:, axis] = a, b, sign * s / 2
        n = np.zeros_like(p)
        n[:, axis] = sign
        points.append(p)
        normals.append(n)
    c, si = np.cos(fit.yaw), np.sin(fit.yaw)
    R = np.array([[c, -si, 0.0], [si, c, 0.0], [0.0, 0.0, 1.0]])
    points = np.concatenate(points) @ R.T + [fit.x, fit.y, s / 2]
    return points, np.concatenate(normals) @ R.T
