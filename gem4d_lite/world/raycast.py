"""Embree ray casting for the renderer (world.renderer): a triangle mesh's scene, the nearest hit per ray
over several scenes, and the static parts merged into one world-frame scene.
"""

from __future__ import annotations

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from gem4d_lite.geometry.camera import transform_points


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
        closer = tfar < self.depth[ray_idx]
        closer &= prim >= 0
        ray_idx = ray_idx[closer]
        self.depth[ray_idx] = tfar[closer]
        self.face[ray_idx] = prim[closer] + face_base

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
        prim = out["primID"]
        hits.merge(idx, out["tfar"], np.where(prim >= 0, self.face_global[prim], -1), 0)

    def first_hits(self, origins: np.ndarray, dirs: np.ndarray) -> Hits:
        """The hits of float32 rays origins (N, 3), dirs (N, 3): what `cast` merges into fresh hits, without merging
        (embree leaves tfar at its start value, 1e37, where it misses; `Hits.finish` sets those depths to inf)."""
        out = self.scene.run(origins, dirs, output=1)
        hits = Hits(0)
        hits.depth = out["tfar"].astype(np.float64)
        hits.face = np.take(self.face_global, out["primID"])
        return hits
