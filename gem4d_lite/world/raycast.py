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
    """Nearest hit per ray over several scenes: depth (N,) meters, part index (N,), face of that part's mesh (N,)."""

    def __init__(self, n: int):
        self.depth = np.full(n, np.inf)
        self.part = np.full(n, -1, dtype=np.int64)
        self.face = np.full(n, -1, dtype=np.int64)

    def merge(self, ray_idx: np.ndarray, tfar: np.ndarray, face: np.ndarray, part_idx) -> None:
        """Keep the hits (ray_idx (n,), tfar (n,), face (n,)) that are strictly closer than the current ones."""
        closer = tfar < self.depth[ray_idx]
        ray_idx = ray_idx[closer]
        self.depth[ray_idx] = tfar[closer]
        self.face[ray_idx] = face[closer]
        self.part[ray_idx] = part_idx if np.isscalar(part_idx) else part_idx[closer]


class StaticScene:
    """Static parts merged into one world-frame scene, with each merged face's part and local face index."""

    def __init__(self, parts: list, indices: list[int], poses: dict[str, np.ndarray]):
        vertices, faces, count = [], [], 0
        for i in indices:
            mesh = parts[i].mesh
            vertices.append(transform_points(poses[parts[i].name][0], mesh.vertices))
            faces.append(mesh.faces + count)
            count += len(mesh.vertices)
        self.face_part = np.concatenate([np.full(len(parts[i].mesh.faces), i) for i in indices])
        self.face_local = np.concatenate([np.arange(len(parts[i].mesh.faces)) for i in indices])
        self.scene = build_scene(np.concatenate(vertices), np.concatenate(faces))

    def cast(self, hits: Hits, origins: np.ndarray, dirs: np.ndarray, ray_idx: np.ndarray | None = None) -> None:
        """Cast float32 rays origins (n, 3), dirs (n, 3) and merge their hits (rays ray_idx, or all)."""
        out = self.scene.run(origins, dirs, output=1)
        hit = out["geomID"] >= 0
        idx = np.nonzero(hit)[0] if ray_idx is None else ray_idx[hit]
        merged = out["primID"][hit].astype(np.int64)
        hits.merge(idx, out["tfar"][hit].astype(np.float64), self.face_local[merged], self.face_part[merged])

    def first_hits(self, origins: np.ndarray, dirs: np.ndarray) -> Hits:
        """The hits of float32 rays origins (N, 3), dirs (N, 3): what `cast` merges into fresh hits, without merging."""
        out = self.scene.run(origins, dirs, output=1)
        hit = out["geomID"] >= 0
        hits = Hits(0)
        hits.depth = np.where(hit, out["tfar"].astype(np.float64), np.inf)
        hits.part = np.where(hit, self.face_part[out["primID"]], -1)
        hits.face = np.where(hit, self.face_local[out["primID"]], -1)
        return hits
