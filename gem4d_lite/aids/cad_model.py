"""The gripper's CAD model for registration (aids.ee_pose): dense surface samples at several openings
and two nearest-point lookups, exact (KD-tree) and approximate (a precomputed voxel grid, O(1)).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from scipy.spatial import cKDTree

from gem4d_lite.aids.config import PoseConfig
from gem4d_lite.world.arm import default_arm


def sample_mesh_surface(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) on a regular grid over every triangle, about `spacing` meters apart, and their
    unit normals (N, 3) (the triangle's; outward for a closed mesh).

    Each triangle is parametrized from its widest-angle corner a as a + u (b - a) + v (c - a),
    with u, v at cell centers ((i + 1/2) / n) and u + v <= 1: for the right triangles of a box
    face this is a square grid, and no sample sits on an edge, so the nearest sample of a point
    on a face lies on that face and carries its normal (point-to-plane ICP needs that).
    Deterministic, unlike random surface sampling, so every run sees the same model.
    """
    points, normals = [], []
    for tri in vertices[faces]:
        cosines = []
        for i in range(3):
            e1, e2 = tri[(i + 1) % 3] - tri[i], tri[(i + 2) % 3] - tri[i]
            cosines.append(np.dot(e1, e2) / (np.linalg.norm(e1) * np.linalg.norm(e2) + 1e-12))
        i = int(np.argmin(cosines))  # the widest angle
        a, b, c = tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]
        nb = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        nc = max(1, int(np.ceil(np.linalg.norm(c - a) / spacing)))
        u, v = np.meshgrid((np.arange(nb) + 0.5) / nb, (np.arange(nc) + 0.5) / nc, indexing="ij")
        keep = u + v <= 1.0
        points.append(a + u[keep, None] * (b - a) + v[keep, None] * (c - a))
        normal = np.cross(b - a, c - a)
        normal = normal / np.linalg.norm(normal) * np.sign(np.dot(normal, np.cross(tri[1] - tri[0], tri[2] - tri[0])))
        normals.append(np.repeat(normal[None], keep.sum(), 0))
    return np.concatenate(points), np.concatenate(normals)


@dataclass(eq=False)
class CadModels:
    """The gripper CAD at several openings, sampled densely, with two nearest-point lookups (ee_link frame).

    All openings share one voxel grid geometry, so a batch of poses can mix openings: pose h
    is compared with the model at `openings[which[h]]`.
    """

    openings: tuple[float, ...]
    points: list[np.ndarray]  # per opening (N_o, 3) surface samples, meters, ee_link frame
    normals: list[np.ndarray]  # per opening (N_o, 3) their outward unit normals
    trees: list[cKDTree]  # per opening, exact nearest neighbour
    all_points: np.ndarray  # (sum N_o, 3) every opening's samples, concatenated
    all_normals: np.ndarray  # (sum N_o, 3) their normals
    grid_origin: np.ndarray  # (3,) corner of the voxel grid, meters
    grid_cell: float  # voxel side, meters
    grid_nearest: np.ndarray  # (O, X, Y, Z) int32: row of all_points nearest to each voxel

    def centroid(self, index: int) -> np.ndarray:
        """(3,) centroid of the samples at openings[index]."""
        return self.points[index].mean(axis=0)

    def visible_centroids(self, world_R_ee: np.ndarray, toward_camera: np.ndarray | None, index: int) -> np.ndarray:
        """(H, 3) ee-frame centroid of the surface a camera sees, for H orientations world_R_ee (H, 3, 3).

        toward_camera: (3,) world unit vector from the object to the camera. Each sample counts
        with the cosine between its normal and that direction (a depth camera samples surfaces
        uniformly in the image, i.e. by projected area) and back faces not at all; occlusion by
        other parts is ignored. With no camera direction: the centroid of all samples.
        """
        if toward_camera is None:
            return np.repeat(self.centroid(index)[None], len(world_R_ee), 0)
        groups, counts, sums = self.normal_groups[index]
        cosine = np.clip(np.einsum("hij,gj,i->hg", world_R_ee, groups, toward_camera), 0.0, None)  # (H, G)
        return (cosine @ sums) / np.maximum(cosine @ counts, 1e-12)[:, None]

    @cached_property
    def normal_groups(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per opening: the distinct normals (G, 3), how many samples carry each (G,) and their sums (G, 3)."""
        out = []
        for points, normals in zip(self.points, self.normals):
            groups, member = np.unique(np.round(normals, 6), axis=0, return_inverse=True)
            member = member.reshape(-1)
            counts = np.bincount(member, minlength=len(groups)).astype(np.float64)
            sums = np.stack([np.bincount(member, points[:, k], len(groups)) for k in range(3)], -1)
            out.append((groups, counts, sums))
        return out

    def nearest(self, query: np.ndarray, which: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact nearest samples (H, M, 3), their normals (H, M, 3) and distances (H, M) of query points
        (H, M, 3) in the ee frame; which (H,): the opening index of each pose."""
        nn, normal, dist = np.empty_like(query), np.empty_like(query), np.empty(query.shape[:-1])
        for o in np.unique(which):
            rows = which == o
            d, idx = self.trees[o].query(query[rows].reshape(-1, 3))
            nn[rows] = self.points[o][idx].reshape(-1, query.shape[1], 3)
            normal[rows] = self.normals[o][idx].reshape(-1, query.shape[1], 3)
            dist[rows] = d.reshape(-1, query.shape[1])
        return nn, normal, dist

    def nearest_approx(self, query: np.ndarray, which: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Like `nearest`, by voxel lookup: the error is up to about one voxel; outside the grid, its border."""
        _, X, Y, Z = self.grid_nearest.shape
        cell = ((query - self.grid_origin) * (1.0 / self.grid_cell)).astype(np.int32)
        np.clip(cell, 0, np.array([X - 1, Y - 1, Z - 1], dtype=np.int32), out=cell)
        first = np.asarray(which, np.int32) * (X * Y * Z)  # where each pose's opening grid starts
        flat = cell[..., 0] * (Y * Z) + cell[..., 1] * Z + cell[..., 2] + first[:, None]
        index = self.grid_nearest.reshape(-1)[flat]
        nn = self.all_points[index]
        diff = query - nn
        return nn, self.all_normals[index], np.sqrt(np.einsum("hmi,hmi->hm", diff, diff))


def _nearest_grid(tree: cKDTree, origin: np.ndarray, shape: tuple[int, int, int], cell: float) -> np.ndarray:
    """(X, Y, Z) int32: per voxel, the index of the sample nearest to the voxel's center (exact, once)."""
    axes = [origin[k] + (np.arange(n) + 0.5) * cell for k, n in enumerate(shape)]
    centers = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return tree.query(centers)[1].reshape(shape).astype(np.int32)


@lru_cache(maxsize=16)
def cad_models(openings: tuple[float, ...], spacing: float = PoseConfig.cad_spacing, grid_cell: float = 0.003,
               grid_margin: float = 0.04) -> CadModels:
    """The EE CAD (`ToyArm.gripper_cad_mesh(opening)`) at each opening, sampled every `spacing` meters (cached)."""
    arm = default_arm()
    points, normals = [], []
    for opening in openings:
        mesh = arm.gripper_cad_mesh(float(opening))
        p, n = sample_mesh_surface(np.asarray(mesh.vertices), np.asarray(mesh.faces), spacing)
        points.append(p)
        normals.append(n)
    stacked = np.concatenate(points)
    origin = stacked.min(axis=0) - grid_margin
    shape = tuple(int(n) for n in np.ceil((stacked.max(axis=0) + grid_margin - origin) / grid_cell) + 1)
    offsets = np.cumsum([0] + [len(p) for p in points])
    trees = [cKDTree(p) for p in points]
    grids = np.stack([_nearest_grid(tree, origin, shape, grid_cell) + offsets[o] for o, tree in enumerate(trees)])
    return CadModels(tuple(float(o) for o in openings), points, normals, trees, stacked, np.concatenate(normals),
                     origin, grid_cell, grids)
