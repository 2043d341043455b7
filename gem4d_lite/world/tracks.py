"""Exact point tracks: surface points carried by their part's pose and projected.

A track point is sampled once on a part's surface, in that part's frame. Its world position
at frame f is world_T_part[f] @ x_local and its pixel is the projection with the camera of
frame f, so tracks satisfy Eq. 1 to float precision. A point is visible when it projects
inside the image, lies in front of the camera, and passes a depth test: the first surface
the renderer finds along the ray through the point's exact (sub-pixel) position is the
point's own surface, within `DEPTH_TOLERANCE`.
"""

from __future__ import annotations

import numpy as np
import trimesh

from gem4d_lite.geometry.camera import project, transform_points
from gem4d_lite.world.renderer import EpisodeRenderer, RenderPart

DEPTH_TOLERANCE = 0.003  # meters (plus 0.2 % of the depth)
SHARES = {"table": 0.3, "objects": 0.35, "robot": 0.35}
TABLE_REGION = ((-0.35, 0.35), (-0.28, 0.38))  # the part of the table in view, world meters


def sample_track_points(parts: list[RenderPart], num_points: int, rng: np.random.Generator
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Points in their parts' frames (P, 3) and the index of the owning part (P,)."""
    if num_points < 4:
        raise ValueError(f"num_tracks must be at least 4, got {num_points}")
    groups = {
        "table": [i for i, p in enumerate(parts) if p.name == "table"],
        "objects": [i for i, p in enumerate(parts) if p.name not in ("room", "table") and not p.name.startswith("link/")],
        "robot": [i for i, p in enumerate(parts) if p.name.startswith("link/")],
    }
    present = [g for g in SHARES if groups[g]]
    if not present:
        raise ValueError("no table, object or robot part to put track points on")
    total_share = sum(SHARES[g] for g in present)
    counts = {g: int(round(SHARES[g] / total_share * num_points)) if g in present else 0 for g in SHARES}
    counts[present[-1]] += num_points - sum(counts.values())
    local, owner = [], []
    for group, indices in groups.items():
        n = counts[group]
        if n == 0:
            continue
        if group == "table":
            (x0, x1), (y0, y1) = TABLE_REGION
            pts = np.stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), np.zeros(n)], -1)
            local.append(pts)
            owner.append(np.full(n, indices[0]))
            continue
        areas = np.array([parts[i].mesh.area for i in indices])
        which = rng.choice(len(indices), size=n, p=areas / areas.sum())
        for j, i in enumerate(indices):
            k = int((which == j).sum())
            if k:
                pts, _ = trimesh.sample.sample_surface(parts[i].mesh, k, seed=int(rng.integers(2**31)))
                local.append(np.asarray(pts))
                owner.append(np.full(k, i))
    return np.concatenate(local), np.concatenate(owner)


def compute_tracks(local_points: np.ndarray, owner: np.ndarray, renderer: EpisodeRenderer,
                   world_T_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel tracks (F, P, 2), visibility (F, P) and world points (F, P, 3) of the track points."""
    F, P = renderer.num_frames, len(local_points)
    world = np.zeros((F, P, 3))
    for i in np.unique(owner):
        sel = owner == i
        world[:, sel] = transform_points(renderer.poses[renderer.parts[i].name], local_points[sel][None])
    cam = transform_points(np.linalg.inv(world_T_cam), world)
    uv, z = project(cam, renderer.K)
    W, H = renderer.width, renderer.height
    in_view = (z > 1e-3) & (uv[..., 0] >= -0.5) & (uv[..., 0] <= W - 0.5) & (uv[..., 1] >= -0.5) & (uv[..., 1] <= H - 0.5)
    visible = np.zeros((F, P), dtype=bool)
    f_idx, p_idx = np.nonzero(in_view)
    if len(f_idx):
        dirs = cam[f_idx, p_idx] / z[f_idx, p_idx, None]
        hits = renderer.cast(f_idx, dirs, world_T_cam)
        depth = z[f_idx, p_idx]
        visible[f_idx, p_idx] = hits.depth >= depth - (DEPTH_TOLERANCE + 0.002 * depth)
    uv = np.where(np.isfinite(uv), uv, 0.0)
    return uv.astype(np.float32), visible, world
