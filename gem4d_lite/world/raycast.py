"""Embree ray casting for the renderer (world.renderer): a triangle mesh's scene, the nearest hit per ray
over several scenes, and the static parts merged into one world-frame scene.
"""

from __future__ import annotations

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from gem4d_lite.geometry.camera import project, transform_points

# (a, b): the directions a u + b v along which `rays_in_polygons` bounds a region of an image, u and v first
BOUND_DIRECTIONS = np.array([[1, 0], [0, 1], [1, 1], [1, -1], [1, 2], [2, 1], [1, -2], [2, -1]], dtype=np.float64)


def build_scene(vertices: np.ndarray, faces: np.ndarray):
    """An embree scene of one triangle mesh: vertices (V, 3) meters, faces (T, 3) vertex indices."""
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene=scene, vertices=np.ascontiguousarray(vertices, dtype=np.float32),
                 indices=np.ascontiguousarray(faces, dtype=np.int32))
    return scene


def is_box(mesh: trimesh.Trimesh) -> bool:
    """Whether the mesh is an axis-aligned box in its own frame (its 8 vertices are its bounds' corners)."""
    vertices = np.asarray(mesh.vertices)
    lo, hi = mesh.bounds
    return len(vertices) == 8 and bool(np.all((vertices == lo) | (vertices == hi)))


def inside_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float) -> bool:
    """Whether points (..., 3) lie `margin` meters inside the box [lo, hi] (3,) (all in the box's frame)."""
    return bool(np.all(points > lo + margin) and np.all(points < hi - margin))


class Hits:
    """Nearest hit per ray over several scenes: depth (N,) meters, face (N,) int32 into all parts' faces concatenated
    (the renderer's order; -1: nothing hit) and, once `finish`ed, the part of that face (N,) int16 (-1: none)."""

    def __init__(self, n: int):
        self.depth = np.full(n, np.inf)
        self.face = np.full(n, -1, dtype=np.int32)
        self.part = None

    def merge(self, ray_idx: np.ndarray, tfar: np.ndarray, prim: np.ndarray, face_base: int) -> None:
        """Keep the hits of one cast (ray_idx (n,), embree's tfar (n,) and primID (n,), -1 where missed) that are
        strictly closer than the current ones; face_base: the offset of the scene's faces in `face`."""
        closer = tfar < np.take(self.depth, ray_idx)
        closer &= prim >= 0
        k = np.flatnonzero(closer)  # one pass over the mask, then three gathers (boolean indexing scans it each time)
        ray_idx = np.take(ray_idx, k)
        self.depth[ray_idx] = np.take(tfar, k)
        self.face[ray_idx] = np.take(prim, k) + face_base

    def finish(self, face_part: np.ndarray) -> None:
        """Set `part` from face_part (T_all + 1,) (its last entry -1, for rays that hit nothing) and the depth of those
        rays to inf."""
        self.part = face_part[self.face]
        missed = self.face < 0
        if missed.any():
            self.depth[missed] = np.inf


class StaticScene:
    """Static parts merged into one world-frame scene, with each merged face's index into all parts' faces."""

    def __init__(self, parts: list, indices: list[int], poses: dict[str, np.ndarray]):
        base = np.cumsum([0] + [len(p.mesh.faces) for p in parts])
        vertices, faces, count = [], [], 0
        for i in indices:
            mesh = parts[i].mesh
            vertices.append(transform_points(poses[parts[i].name][0], mesh.vertices))
            faces.append(mesh.faces + count)
            count += len(mesh.vertices)
        # the merged faces' global indices, then -1: primID -1 (a miss) maps to face -1
        self.face_global = np.concatenate([np.arange(base[i], base[i + 1]) for i in indices] + [[-1]]).astype(np.int32)
        self.scene = build_scene(np.concatenate(vertices), np.concatenate(faces))

    def cast(self, hits: Hits, origins: np.ndarray, dirs: np.ndarray, ray_idx: np.ndarray | None = None) -> None:
        """Cast float32 rays origins (n, 3), dirs (n, 3) and merge their hits (rays ray_idx, or all)."""
        out = self.scene.run(origins, dirs, output=1)
        idx = np.arange(len(origins)) if ray_idx is None else ray_idx
        hits.merge(idx, out["tfar"], np.take(self.face_global, out["primID"]), 0)  # face_global[-1] = -1: a miss

    def first_hits(self, origins: np.ndarray, dirs: np.ndarray) -> Hits:
        """The hits of float32 rays origins (N, 3), dirs (N, 3): what `cast` merges into fresh hits, without merging
        (embree leaves tfar at its start value, 1e37, where it misses; `Hits.finish` sets those depths to inf)."""
        out = self.scene.run(origins, dirs, output=1)
        hits = Hits(0)
        hits.depth = out["tfar"].astype(np.float64)
        hits.face = np.take(self.face_global, out["primID"])
        return hits


def projected_bounds(cam_T_box: np.ndarray, corners: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of boxes' images along BOUND_DIRECTIONS: lo, hi (..., D) of a u + b v over the projections of the
    corners (..., 8, 3) (box frames) seen from cam_T_box (..., 4, 4), K (3, 3), widened by |a| + |b| (1 pixel
    along u and along v); -inf / +inf where a corner lies behind the camera (then the bounds cut nothing)."""
    pc = transform_points(cam_T_box, corners)  # (..., 8, 3)
    behind = np.any(pc[..., 2] <= 1e-3, axis=-1)
    uv, _ = project(np.where(behind[..., None, None], 1.0, pc), K)
    coords = np.moveaxis(uv, -2, 0) @ BOUND_DIRECTIONS.T  # (8, ..., D): corners first, for whole-array min / max
    margin = np.abs(BOUND_DIRECTIONS).sum(1)
    lo, hi = coords.min(0) - margin, coords.max(0) + margin
    lo[behind], hi[behind] = -np.inf, np.inf
    return lo, hi


def rays_in_polygons(lo: np.ndarray, hi: np.ndarray, image: np.ndarray, width: int, height: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The pixels, as ray indices into images of height x width pixels stored image-major and row-major, of R
    polygons: polygon r on image image[r] (R,) is where lo[r, k] <= a u + b v <= hi[r, k] for every direction
    (a, b) = BOUND_DIRECTIONS[k] (lo, hi: (R, D) pixels). Returns the rays (n,) and their polygon (n,), by polygon
    (ascending), then row-major.

    A polygon's pixels are one run of consecutive ray indices per pixel row (a few hundred runs in all), so the
    rays are arange(n) plus each run's offset, repeated over the run: no mask over every pixel, no per-pixel
    division. Per row v, the bounds of direction k with a > 0 give (lo - b v) / a <= u <= (hi - b v) / a."""
    v0 = np.clip(np.ceil(lo[:, 1]), 0, height).astype(np.int64)  # (R,) each polygon's rows
    rows = np.maximum(np.clip(np.floor(hi[:, 1]) + 1, 0, height).astype(np.int64) - v0, 0)
    run_poly = np.repeat(np.arange(len(lo)), rows)  # (S,) the polygon of each run
    v = v0[run_poly] + np.arange(run_poly.size) - np.repeat(np.cumsum(rows) - rows, rows)  # (S,) the run's row
    along_u = BOUND_DIRECTIONS[:, 0] != 0
    a, b = (BOUND_DIRECTIONS[along_u, k, None] for k in (0, 1))  # (D', 1)
    bv = b * v  # (D', S): by direction, so that the max and min below are whole-row passes
    start = np.take(lo.T[along_u], run_poly, axis=1)
    start -= bv
    start /= a
    end = np.take(hi.T[along_u], run_poly, axis=1)
    end -= bv
    end /= a
    start = np.clip(np.ceil(start, out=start).max(0), 0, width).astype(np.int64)
    end = np.floor(end, out=end).min(0) + 1
    run_len = np.maximum(np.clip(end, 0, width).astype(np.int64) - start, 0)
    run_first = image[run_poly] * (height * width) + v * width + start  # (S,) the run's first ray
    rays = np.arange(run_len.sum()) + np.repeat(run_first - (np.cumsum(run_len) - run_len), run_len)
    return rays, np.repeat(run_poly, run_len)
