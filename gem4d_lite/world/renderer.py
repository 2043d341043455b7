"""Ray-casting renderer (trimesh meshes, embree through embreex): RGB, z-depth and instance ids.

Parts that keep one pose for the whole episode are merged into one embree scene, built once;
every moving part (arm links, a carried or pushed block) keeps its own scene in its local
frame, and the camera rays are moved into that frame instead of moving the mesh. Rays of all
frames are cast in one call per scene, and a moving part only receives the rays inside its
projected bounding box. Ray directions are (x, y, 1) in the camera frame, so the hit
distance `tfar` is directly the z-depth.

Shading: albedo (base color x blob texture) times (ambient + diffuse * max(0, n . l)).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from gem4d_lite.geometry.camera import pixel_grid, project, transform_points
from gem4d_lite.world.assets import BlobTexture

LIGHT_DIRECTION = np.array([-0.35, -0.55, 1.0]) / np.linalg.norm([-0.35, -0.55, 1.0])
AMBIENT, DIFFUSE = 0.45, 0.6


@dataclass
class RenderPart:
    """One rigid piece of geometry: its mesh in its own frame, its instance id and appearance."""

    name: str
    instance_id: int
    mesh: trimesh.Trimesh
    color: tuple[float, float, float]
    texture: BlobTexture | None = None
    _scene: object = field(default=None, repr=False)

    def embree_scene(self):
        """The part's embree scene in its local frame (built once, cached on the part)."""
        if self._scene is None:
            self._scene = _build_scene(self.mesh.vertices, self.mesh.faces)
        return self._scene


@dataclass
class RenderedFrames:
    rgb: np.ndarray  # (F, H, W, 3) uint8
    depth: np.ndarray  # (F, H, W) float32 meters
    instance: np.ndarray  # (F, H, W) int16


def _build_scene(vertices: np.ndarray, faces: np.ndarray):
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene=scene, vertices=np.ascontiguousarray(vertices, dtype=np.float32),
                 indices=np.ascontiguousarray(faces, dtype=np.int32))
    return scene


class _Hits:
    """Nearest hit per ray over several scenes: depth, part index and local hit point."""

    def __init__(self, n: int):
        self.depth = np.full(n, np.inf)
        self.part = np.full(n, -1, dtype=np.int64)
        self.face = np.full(n, -1, dtype=np.int64)

    def merge(self, ray_idx, tfar, face, part_idx):
        closer = tfar < self.depth[ray_idx]
        ray_idx = ray_idx[closer]
        self.depth[ray_idx] = tfar[closer]
        self.face[ray_idx] = face[closer]
        self.part[ray_idx] = part_idx if np.isscalar(part_idx) else part_idx[closer]


class EpisodeRenderer:
    """Renders one episode: fixed parts, per-frame part poses and camera poses.

    parts: the RenderParts; poses: name -> (F, 4, 4) world_T_part; K: (3, 3); size: (W, H).
    """

    def __init__(self, parts: list[RenderPart], poses: dict[str, np.ndarray], K: np.ndarray, width: int, height: int):
        self.parts = parts
        self.K = np.asarray(K, dtype=np.float64)
        self.width, self.height = width, height
        missing = [p.name for p in parts if p.name not in poses]
        if missing:
            raise ValueError(f"no poses given for parts {missing}")
        self.poses = {p.name: np.asarray(poses[p.name], dtype=np.float64) for p in parts}
        for name, pose in self.poses.items():
            if pose.ndim != 3 or pose.shape[1:] != (4, 4):
                raise ValueError(f"poses[{name!r}] must be (F, 4, 4), got {pose.shape}")
            if not np.all(np.isfinite(pose)):
                raise ValueError(f"poses[{name!r}] contains non-finite values")
        self.num_frames = next(iter(self.poses.values())).shape[0]
        is_static = {p.name: np.abs(self.poses[p.name] - self.poses[p.name][:1]).max() == 0.0 for p in parts}
        self.static_parts = [i for i, p in enumerate(parts) if is_static[p.name]]
        self.moving_parts = [i for i, p in enumerate(parts) if not is_static[p.name]]
        self._static_scene, self._static_face_part, self._static_face_offset = self._merge_static()
        self._part_T_world = {i: np.linalg.inv(self.poses[parts[i].name]) for i in self.moving_parts}
        self._local_dirs = self._pixel_directions()

    def _merge_static(self):
        vertices, faces, face_part, offsets = [], [], [], {}
        count = 0
        for i in self.static_parts:
            mesh = self.parts[i].mesh
            vertices.append(transform_points(self.poses[self.parts[i].name][0], mesh.vertices))
            faces.append(mesh.faces + count)
            offsets[i] = sum(len(f) for f in faces[:-1])
            face_part.append(np.full(len(mesh.faces), i))
            count += len(mesh.vertices)
        if not vertices:
            return None, np.zeros(0, dtype=np.int64), {}
        scene = _build_scene(np.concatenate(vertices), np.concatenate(faces))
        return scene, np.concatenate(face_part), offsets

    def _pixel_directions(self) -> np.ndarray:
        uv = pixel_grid(self.height, self.width).reshape(-1, 2)
        y = (uv[:, 1] - self.K[1, 2]) / self.K[1, 1]
        x = (uv[:, 0] - self.K[0, 2] - self.K[0, 1] * y) / self.K[0, 0]
        return np.stack([x, y, np.ones_like(x)], -1)  # (H*W, 3), z = 1

    # ------------------------------------------------------------------ casting
    def cast(self, frame_index: np.ndarray, dirs_cam: np.ndarray, world_T_cam: np.ndarray) -> _Hits:
        """Nearest hits of rays from each frame's camera center along camera-frame directions (z = 1).

        frame_index: (N,) frame of each ray; dirs_cam: (N, 3); world_T_cam: (F, 4, 4). Returns hits
        whose `depth` is the z-depth of the first surface along each ray (inf when nothing is hit).
        """
        n = len(frame_index)
        hits = _Hits(n)
        R = world_T_cam[frame_index, :3, :3]
        origins = world_T_cam[frame_index, :3, 3]
        dirs_world = np.einsum("nij,nj->ni", R, dirs_cam)
        if self._static_scene is not None:
            out = self._static_scene.run(origins.astype(np.float32), dirs_world.astype(np.float32), output=1)
            hit = out["geomID"] >= 0
            idx = np.nonzero(hit)[0]
            faces = out["primID"][hit].astype(np.int64)
            hits.merge(idx, out["tfar"][hit].astype(np.float64), faces, self._static_face_part[faces])
        pixel_x = dirs_cam[:, 0] * self.K[0, 0] + dirs_cam[:, 1] * self.K[0, 1] + self.K[0, 2]
        pixel_y = dirs_cam[:, 1] * self.K[1, 1] + self.K[1, 2]
        cam_T_world = np.linalg.inv(world_T_cam)
        for i in self.moving_parts:
            part = self.parts[i]
            sel = self._rays_near_part(part, frame_index, pixel_x, pixel_y, cam_T_world)
            if len(sel) == 0:
                continue
            T = self._part_T_world[i][frame_index[sel]]
            o_local = np.einsum("nij,nj->ni", T[:, :3, :3], origins[sel]) + T[:, :3, 3]
            d_local = np.einsum("nij,nj->ni", T[:, :3, :3], dirs_world[sel])
            out = part.embree_scene().run(o_local.astype(np.float32), d_local.astype(np.float32), output=1)
            hit = out["geomID"] >= 0
            hits.merge(sel[hit], out["tfar"][hit].astype(np.float64), out["primID"][hit].astype(np.int64), i)
        return hits

    def _rays_near_part(self, part: RenderPart, frame_index: np.ndarray, pixel_x: np.ndarray, pixel_y: np.ndarray,
                        cam_T_world: np.ndarray) -> np.ndarray:
        """Indices of rays inside the part's projected bounding box (1-pixel margin), all frames at once."""
        corners = trimesh.bounds.corners(part.mesh.bounds)  # (8, 3)
        cam_T_part = cam_T_world @ self.poses[part.name]  # (F, 4, 4)
        pc = transform_points(cam_T_part, corners[None])  # (F, 8, 3)
        behind = np.any(pc[..., 2] <= 1e-3, axis=1)  # (F,): a corner behind the camera -> test every ray
        uv, _ = project(np.where(behind[:, None, None], 1.0, pc), self.K)
        lo, hi = uv.min(1) - 1.0, uv.max(1) + 1.0  # (F, 2)
        lo[behind], hi[behind] = -np.inf, np.inf
        f = frame_index
        keep = (pixel_x >= lo[f, 0]) & (pixel_x <= hi[f, 0]) & (pixel_y >= lo[f, 1]) & (pixel_y <= hi[f, 1])
        return np.nonzero(keep)[0]

    # ------------------------------------------------------------------ shading
    def render(self, world_T_cam: np.ndarray) -> RenderedFrames:
        """Render every frame. world_T_cam: (F, 4, 4)."""
        F, H, W = self.num_frames, self.height, self.width
        world_T_cam = np.asarray(world_T_cam, dtype=np.float64)
        if world_T_cam.shape != (F, 4, 4):
            raise ValueError(f"world_T_cam must be ({F}, 4, 4), got {world_T_cam.shape}")
        if not np.all(np.isfinite(world_T_cam)):
            raise ValueError("world_T_cam contains non-finite values")
        pixels = H * W
        frame_index = np.repeat(np.arange(F), pixels)
        dirs_cam = np.tile(self._local_dirs, (F, 1))
        hits = self.cast(frame_index, dirs_cam, world_T_cam)
        if np.any(hits.part < 0):
            raise RuntimeError("a camera ray left the scene: the room box must enclose the camera")
        rgb = np.zeros((F * pixels, 3))
        instance = np.zeros(F * pixels, dtype=np.int16)
        origins = world_T_cam[frame_index, :3, 3]
        dirs_world = np.einsum("nij,nj->ni", world_T_cam[frame_index, :3, :3], dirs_cam)
        points_world = origins + hits.depth[:, None] * dirs_world
        for i, part in enumerate(self.parts):
            sel = np.nonzero(hits.part == i)[0]
            if len(sel) == 0:
                continue
            pose = self.poses[part.name][frame_index[sel]]
            local = np.einsum("nji,nj->ni", pose[:, :3, :3], points_world[sel] - pose[:, :3, 3])
            face = hits.face[sel] - self._static_face_offset.get(i, 0)
            normal_world = np.einsum("nij,nj->ni", pose[:, :3, :3], part.mesh.face_normals[face])
            facing = np.einsum("ni,ni->n", normal_world, dirs_world[sel]) > 0
            normal_world[facing] *= -1
            albedo = (part.texture.albedo(local, part.color) if part.texture is not None
                      else np.broadcast_to(np.asarray(part.color), (len(sel), 3)))
            light = AMBIENT + DIFFUSE * np.clip(normal_world @ LIGHT_DIRECTION, 0.0, None)
            rgb[sel] = albedo * light[:, None]
            instance[sel] = part.instance_id
        return RenderedFrames(
            rgb=(np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8).reshape(F, H, W, 3),
            depth=hits.depth.astype(np.float32).reshape(F, H, W),
            instance=instance.reshape(F, H, W),
        )
