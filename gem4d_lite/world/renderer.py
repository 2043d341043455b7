"""Ray-casting renderer (trimesh meshes, embree through embreex): RGB, z-depth and instance ids.

Ray directions are (x, y, 1) in the camera frame, so the hit distance `tfar` is directly the
z-depth. Every embree scene is built once per renderer (never per frame or per render):

* the static parts (one pose for the whole episode) except the enclosure are merged into one
  world-frame scene, cast once for all rays of all frames;
* every moving part (arm links, a carried or pushed block) keeps its own scene in its local
  frame (cached on the part, so the arm's links are built once per process). The camera rays
  are moved into that frame instead of moving the mesh, all moving parts' rays in one batch,
  and a part only receives the rays inside its projected bounding box (1-pixel margin): for
  `render`'s pixel grid one rectangle per frame, cut out by index arithmetic, not a mask over every ray;
* the enclosure (the room: a box that holds every other part at every frame, and every
  camera) is cast last and only for the rays that hit nothing else: a ray that starts inside a
  box leaves it behind everything the box holds, so no ray's nearest hit changes.

Per-ray vectors are stored by coordinate, (3, N) arrays ("structure of arrays"): a coordinate
is one contiguous row, so a dot product or a coordinate's update is a few whole-row numpy
passes instead of strided (N, 3) column access; embree gets (N, 3) float32 copies. A hit is
its depth and its face's index into all parts' faces concatenated (`Hits.face`), which is also
the row block of the per-(face, frame) tables built once per renderer: the world normal and its
dot with the light. Shading is one vectorized pass over all pixels of all frames; only the
blob-texture weights (the nearest blob of each hit point: `BlobTexture.weight`, a grid lookup
that returns cKDTree's answer bit for bit, see textures.BlobTexture) and the hit points in part
frames are per part. Albedo (base color x blob texture, `textures.tint_rows`) times
(ambient + diffuse * max(0, n . l)).

Every value is computed with the same float operations, element for element, as the per-part
renderer this replaced, so depth, ids, RGB and tracks are bit-identical on one host
(tests/world/test_render_pinned.py, tests/world/test_renderer_paths.py). In particular a 3-term
dot product is written out in the order numpy's einsum sums it ((p0 + p2) + p1, `_dot3`) or
np.einsum("nji,nj->ni") does (left to right), whichever the replaced code used. What a 64x64
render of 9 frames costs: `python -m gem4d_lite.bench.rendering` (embree, texture lookups, numpy).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from gem4d_lite.geometry.camera import pixel_grid, project, transform_points
from gem4d_lite.world.raycast import Hits, StaticScene, build_scene, is_box
from gem4d_lite.world.textures import BlobTexture, tint_rows

LIGHT_DIRECTION = np.array([-0.35, -0.55, 1.0]) / np.linalg.norm([-0.35, -0.55, 1.0])
AMBIENT, DIFFUSE = 0.45, 0.6
ENCLOSURE_MARGIN = 1e-3  # meters: how far inside the enclosure box every other part and camera must stay


def _dot3(a0, a1, a2, b0, b1, b2) -> np.ndarray:
    """a . b of 3-vectors given by coordinates (arrays or scalars that broadcast), summed as np.einsum sums a
    length-3 contraction ("ni,ni->n", "nij,nj->ni"): (a0 b0 + a2 b2) + a1 b1, the order of its 2-lane SIMD loop
    (numpy's baseline build, the same on AVX2 and AVX-512 hosts; tests/world/test_renderer_paths.py checks it)."""
    out = a0 * b0
    out += a2 * b2
    out += a1 * b1
    return out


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
            self._scene = build_scene(self.mesh.vertices, self.mesh.faces)
        return self._scene


@dataclass
class RenderedFrames:
    rgb: np.ndarray  # (F, H, W, 3) uint8
    depth: np.ndarray  # (F, H, W) float32 meters
    instance: np.ndarray  # (F, H, W) int16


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
        self._stacked_poses = np.stack([self.poses[p.name] for p in parts])  # (P, F, 4, 4) world_T_part
        self._bounds = np.array([p.mesh.bounds for p in parts]).reshape(-1, 2, 3)  # (P, 2, 3) lo, hi, part frames
        self._corners = [trimesh.bounds.corners(b) for b in self._bounds]  # (8, 3) each, part frame
        face_counts = [len(p.mesh.faces) for p in parts]
        self._face_base = np.cumsum([0] + face_counts)[:-1]  # (P,) offset of each part's faces in Hits.face
        self._face_part = np.append(np.repeat(np.arange(len(parts)), face_counts), -1).astype(np.int16)  # [-1]: none
        self._build_scenes()
        self._local_dirs = self._pixel_directions()
        self._frame_of_pixel = np.repeat(np.arange(self.num_frames, dtype=np.int32), height * width)  # render's rays
        self._colors = np.array([p.color for p in parts], dtype=np.float64)  # (P, 3)
        self._colors_in_unit_range = bool(np.all((self._colors >= 0.0) & (self._colors <= 1.0)))
        self._instance_ids = np.array([p.instance_id for p in parts], dtype=np.int16)  # (P,)
        identity = np.broadcast_to(np.eye(4), (self.num_frames, 4, 4))
        self._pose_kind = ["identity" if np.array_equal(self._stacked_poses[i], identity)
                           else "static" if i in self.static_parts else "moving" for i in range(len(parts))]
        self._normal_table, self._n_dot_l_table = self._normal_tables()
        R_t = np.concatenate([self._stacked_poses[..., :3, :3].reshape(len(parts), -1, 9),
                              self._stacked_poses[..., :3, 3]], axis=2)  # (P, F, 12)
        self._part_R_t = np.ascontiguousarray(R_t.transpose(0, 2, 1))  # (P, 12, F): world_R_part by row, then t

    def _build_scenes(self) -> None:
        """The embree scenes, once: the enclosure's, the other static parts' merged, the moving parts' own."""
        self._enclosure = self._find_enclosure()
        inner = [i for i in self.static_parts if i != self._enclosure]
        self._inner_scene = StaticScene(self.parts, inner, self.poses) if inner else None
        self._enclosure_scene = (StaticScene(self.parts, [self._enclosure], self.poses)
                                 if self._enclosure is not None else None)
        for i in self.moving_parts:
            self.parts[i].embree_scene()
        M, F = len(self.moving_parts), self.num_frames
        self._moving_poses = self._stacked_poses[self.moving_parts]  # (M, F, 4, 4) world_T_part
        self._moving_T_world = np.linalg.inv(self._moving_poses)  # (M, F, 4, 4) part_T_world
        self._moving_R_world = np.ascontiguousarray(self._moving_T_world[..., :3, :3])  # (M, F, 3, 3)
        self._moving_R_rows = self._moving_R_world.reshape(M * F, 9).T.copy()  # (9, M*F): entry 3 i + j is R[i, j]
        self._moving_corners = np.array([self._corners[i] for i in self.moving_parts]).reshape(-1, 8, 3)  # (M, 8, 3)

    def _pixel_directions(self) -> np.ndarray:
        """Camera-frame ray directions (H*W, 3), z = 1, of the pixel centers in row-major order."""
        uv = pixel_grid(self.height, self.width).reshape(-1, 2)
        y = (uv[:, 1] - self.K[1, 2]) / self.K[1, 1]
        x = (uv[:, 0] - self.K[0, 2] - self.K[0, 1] * y) / self.K[0, 0]
        return np.stack([x, y, np.ones_like(x)], -1)  # (H*W, 3), z = 1

    # ------------------------------------------------------------------ enclosure
    def _find_enclosure(self) -> int | None:
        """The static box part that holds every other part at every frame ENCLOSURE_MARGIN inside it, if any."""
        world_corners = transform_points(self._stacked_poses, np.array(self._corners)[:, None])  # (P, F, 8, 3)
        for e in self.static_parts:
            if not is_box(self.parts[e].mesh):
                continue
            others = np.delete(world_corners, e, axis=0)
            if self._inside_enclosure(e, transform_points(np.linalg.inv(self._stacked_poses[e, 0]), others)):
                return e
        return None

    def _inside_enclosure(self, e: int, points_e: np.ndarray) -> bool:
        """Whether points (..., 3) given in the enclosure's frame lie ENCLOSURE_MARGIN inside its box."""
        lo, hi = self._bounds[e]
        return bool(np.all(points_e > lo + ENCLOSURE_MARGIN) and np.all(points_e < hi - ENCLOSURE_MARGIN))

    def _cameras_inside_enclosure(self, world_T_cam: np.ndarray) -> bool:
        """Whether every camera center of world_T_cam (F, 4, 4) lies ENCLOSURE_MARGIN inside the enclosure."""
        e = self._enclosure
        return self._inside_enclosure(e, transform_points(np.linalg.inv(self._stacked_poses[e, 0]), world_T_cam[:, :3, 3]))

    # ------------------------------------------------------------------ casting
    def cast(self, frame_index: np.ndarray, dirs_cam: np.ndarray, world_T_cam: np.ndarray) -> Hits:
        """Nearest hits of rays from each frame's camera center along camera-frame directions (z = 1).

        frame_index: (N,) frame of each ray; dirs_cam: (N, 3); world_T_cam: (F, 4, 4). Returns hits
        whose `depth` is the z-depth of the first surface along each ray (inf when nothing is hit).
        """
        R = world_T_cam[frame_index, :3, :3].transpose(1, 2, 0)  # (3, 3, N)
        dirs_world = np.stack([_dot3(*R[i], *dirs_cam.T) for i in range(3)])  # (3, N), as render sums it
        pixel_x = dirs_cam[:, 0] * self.K[0, 0] + dirs_cam[:, 1] * self.K[0, 1] + self.K[0, 2]
        pixel_y = dirs_cam[:, 1] * self.K[1, 1] + self.K[1, 2]
        lo, hi = self._pixel_bounds(np.linalg.inv(world_T_cam))
        f = frame_index
        sel = [np.nonzero((pixel_x >= lo[m, f, 0]) & (pixel_x <= hi[m, f, 0]) & (pixel_y >= lo[m, f, 1])
                          & (pixel_y <= hi[m, f, 1]))[0] for m in range(len(self.moving_parts))]
        F = self.num_frames
        rows = [m * F + frame_index[s] for m, s in enumerate(sel)]
        origins32 = np.take(world_T_cam[:, :3, 3].astype(np.float32), frame_index, axis=0)
        return self._cast(frame_index, dirs_world, origins32, world_T_cam, sel, rows)

    def _cast(self, frame_index: np.ndarray, dirs_world: np.ndarray, origins32: np.ndarray, world_T_cam: np.ndarray,
              sel: list[np.ndarray], rows: list[np.ndarray], dirs32: np.ndarray | None = None) -> Hits:
        """Nearest hits of the world rays along dirs_world (3, N) from the camera centers origins32 (N, 3) float32 of
        frames frame_index (N,) of world_T_cam (F, 4, 4); sel[m]: the rays (n_m,) that moving part
        self.moving_parts[m] may hit, rows[m]: their (part m, frame) rows m * F + frame (n_m,). dirs32: dirs_world.T
        as (N, 3) float32, if at hand."""
        if dirs32 is None:
            dirs32 = np.ascontiguousarray(dirs_world.T, dtype=np.float32)
        enclosure_last = self._enclosure is not None and self._cameras_inside_enclosure(world_T_cam)
        if self._inner_scene is not None and (enclosure_last or self._enclosure is None):
            hits = self._inner_scene.first_hits(origins32, dirs32)
        else:
            hits = Hits(len(frame_index))
            if self._enclosure is not None:
                self._enclosure_scene.cast(hits, origins32, dirs32)
            if self._inner_scene is not None:
                self._inner_scene.cast(hits, origins32, dirs32)
        if self.moving_parts:
            self._cast_moving(hits, sel, rows, world_T_cam[:, :3, 3], dirs_world)
        if enclosure_last:
            missed = np.flatnonzero(hits.face < 0)
            if len(missed):
                self._enclosure_scene.cast(hits, np.take(origins32, missed, axis=0), np.take(dirs32, missed, axis=0),
                                           missed)
        hits.finish(self._face_part)
        return hits

    def _cast_moving(self, hits: Hits, sel: list[np.ndarray], rows: list[np.ndarray], centers: np.ndarray,
                     dirs_world: np.ndarray) -> None:
        """Move the rays sel[m] (rows[m]: their (part, frame) rows) into moving part m's frame (all parts in one
        batch), cast them into the part's own scene and merge the hits, part after part. centers: (F, 3) cameras,
        dirs_world: (3, N)."""
        counts = [len(s) for s in sel]
        rays, row = np.concatenate(sel), np.concatenate(rows)
        M, F = len(sel), len(centers)
        R, t = self._moving_R_world.reshape(M * F, 3, 3), self._moving_T_world[..., :3, 3].reshape(M * F, 3)
        camera_local = np.einsum("nij,nj->ni", R, np.tile(centers, (M, 1))) + t  # (M*F, 3): each part, frame
        o_local = np.take(camera_local.astype(np.float32), row, axis=0)  # every ray of a frame starts there
        r = np.take(self._moving_R_rows, row, axis=1)  # (9, n): each ray's part_R_world
        d = np.take(dirs_world, rays, axis=1)  # (3, n)
        d_local = np.empty((len(rays), 3), np.float32)
        for i in range(3):  # part_R_world @ d, as np.einsum("nij,nj->ni") sums it
            d_local[:, i] = _dot3(r[3 * i], r[3 * i + 1], r[3 * i + 2], d[0], d[1], d[2])
        start = 0
        for m, i in enumerate(self.moving_parts):
            end = start + counts[m]
            if end > start:
                out = self.parts[i].embree_scene().run(o_local[start:end], d_local[start:end], output=1)
                hits.merge(sel[m], out["tfar"], out["primID"], self._face_base[i])
            start = end

    def _pixel_bounds(self, cam_T_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Projected bounding boxes of the moving parts with a 1-pixel margin: lo, hi (M, F, 2) pixels, -inf / +inf
        where a corner lies behind the camera (then every ray is tested)."""
        cam_T_part = cam_T_world[None] @ self._moving_poses  # (M, F, 4, 4)
        pc = transform_points(cam_T_part, self._moving_corners[:, None])  # (M, F, 8, 3)
        behind = np.any(pc[..., 2] <= 1e-3, axis=2)  # (M, F)
        uv, _ = project(np.where(behind[..., None, None], 1.0, pc), self.K)
        lo, hi = uv.min(2) - 1.0, uv.max(2) + 1.0
        lo[behind], hi[behind] = -np.inf, np.inf
        return lo, hi

    def _pixel_rays_near_parts(self, cam_T_world: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """For each moving part m, render's rays (frame-major, row-major pixels) inside its projected bounding box,
        one rectangle per frame: (n_m,) ray indices, and their (part, frame) rows m * F + frame (n_m,)."""
        F, W, H = self.num_frames, self.width, self.height
        lo, hi = self._pixel_bounds(cam_T_world)
        u0 = np.clip(np.ceil(lo[..., 0]), 0, W).astype(np.int64)  # (M, F)
        u1 = np.clip(np.floor(hi[..., 0]) + 1, 0, W).astype(np.int64)
        v0 = np.clip(np.ceil(lo[..., 1]), 0, H).astype(np.int64)
        v1 = np.clip(np.floor(hi[..., 1]) + 1, 0, H).astype(np.int64)
        width = np.maximum(u1 - u0, 0)
        count = (width * np.maximum(v1 - v0, 0)).ravel()  # (M*F,) rays per rectangle, part-major then frame
        first = np.arange(F) * (H * W) + v0 * W + u0  # (M, F) ray index of each rectangle's top-left pixel
        start = np.cumsum(count) - count
        rect = np.repeat(np.arange(count.size), count)  # the rectangle of each selected ray, in order: its row
        k = np.arange(rect.size) - start[rect]  # row-major position inside its rectangle
        w = width.ravel()[rect]
        rays = first.ravel()[rect] + (k // w) * W + k % w
        cut = np.cumsum(count.reshape(len(self.moving_parts), F).sum(1))[:-1]
        return np.split(rays, cut), np.split(rect, cut)

    # ------------------------------------------------------------------ rendering
    def render(self, world_T_cam: np.ndarray) -> RenderedFrames:
        """Render every frame. world_T_cam: (F, 4, 4)."""
        F, H, W = self.num_frames, self.height, self.width
        world_T_cam = np.asarray(world_T_cam, dtype=np.float64)
        if world_T_cam.shape != (F, 4, 4):
            raise ValueError(f"world_T_cam must be ({F}, 4, 4), got {world_T_cam.shape}")
        if not np.all(np.isfinite(world_T_cam)):
            raise ValueError("world_T_cam contains non-finite values")
        pixels = H * W
        R, centers = world_T_cam[:, :3, :3], world_T_cam[:, :3, 3]
        x, y = self._local_dirs[:, 0], self._local_dirs[:, 1]
        dirs = np.empty((3, F, pixels))  # world directions: world_R_cam @ (x, y, 1), einsum's order of the sum
        for i in range(3):
            np.multiply(R[:, i, 0, None], x, out=dirs[i])
            dirs[i] += R[:, i, 2, None]
            dirs[i] += R[:, i, 1, None] * y
        dirs = dirs.reshape(3, F * pixels)
        dirs32 = np.empty((F * pixels, 3), np.float32)
        dirs32.T[...] = dirs
        origins32 = np.repeat(centers.astype(np.float32), pixels, axis=0)
        hits = self._cast(self._frame_of_pixel, dirs, origins32, world_T_cam,
                          *self._pixel_rays_near_parts(np.linalg.inv(world_T_cam)), dirs32=dirs32)
        if np.any(hits.face < 0):
            raise RuntimeError("a camera ray left the scene: the room box must enclose the camera")
        points = np.empty((3, F, pixels))  # camera center + depth * direction
        for c in range(3):
            np.multiply(hits.depth.reshape(F, pixels), dirs[c].reshape(F, pixels), out=points[c])
            points[c] += centers[:, c, None]
        albedo = self._shade(hits, self._frame_of_pixel, points.reshape(3, -1), dirs)  # (3, N) linear RGB
        np.clip(albedo, 0, 1, out=albedo)
        albedo *= 255
        albedo += 0.5
        rgb = np.empty((F * pixels, 3), np.uint8)
        rgb.T[...] = albedo  # truncation toward zero, as astype(np.uint8)
        return RenderedFrames(
            rgb=rgb.reshape(F, H, W, 3),
            depth=hits.depth.astype(np.float32).reshape(F, H, W),
            instance=self._instance_ids[hits.part].reshape(F, H, W),
        )

    # ------------------------------------------------------------------ shading
    def _shade(self, hits: Hits, frame_index: np.ndarray, points: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Linear RGB (3, N), [0, 1] before clipping, of the hits at world points (3, N) along dirs (3, N):
        albedo * (ambient + diffuse * max(0, n . l)), n turned toward the camera."""
        groups = self._pixels_by_part(hits.part)
        row = hits.face * self.num_frames
        row += frame_index  # (N,) into the normal tables
        normal = np.take(self._normal_table, row, axis=1)  # (3, N) world
        facing = _dot3(normal[0], normal[1], normal[2], dirs[0], dirs[1], dirs[2]) > 0
        light = np.take(self._n_dot_l_table, row)
        np.negative(light, out=light, where=facing)  # n . l with the normal flipped toward the camera
        for sel in groups.values():
            if len(sel) == 1:  # numpy's (1, 3) @ (3,) rounds differently from its (n, 3) @ (3,): keep those bits
                n = normal[:, sel].T
                light[sel] = np.where(facing[sel, None], -n, n) @ LIGHT_DIRECTION
        np.maximum(light, 0.0, out=light)
        light *= DIFFUSE
        light += AMBIENT
        albedo = np.take(self._colors.T, hits.part, axis=1)  # (3, N): the untextured parts' albedo
        weight = np.zeros(len(hits.part))  # blob-texture weights; tint(color, 0) is the color itself
        blob_rows, other = [], []
        for i, sel in groups.items():
            texture = self.parts[i].texture
            if isinstance(texture, BlobTexture):  # tinted below, all blob-textured parts at once
                weight[sel] = texture.weight(self._local_points(i, sel, frame_index, points).T)
                blob_rows.append(sel)
            elif texture is not None:
                other.append((i, sel))
        if blob_rows:
            if self._colors_in_unit_range:  # tint(base, 0) = clip(base * 1.0) = base: tint every pixel at once
                albedo = tint_rows(albedo, weight)
            else:
                rows = np.concatenate(blob_rows)
                albedo[:, rows] = tint_rows(np.take(albedo, rows, axis=1), weight[rows])
        for i, sel in other:
            local = np.ascontiguousarray(self._local_points(i, sel, frame_index, points).T)
            albedo[:, sel] = self.parts[i].texture.albedo(local, self.parts[i].color).T
        albedo *= light
        return albedo

    def _local_points(self, i: int, sel: np.ndarray, frame_index: np.ndarray, points: np.ndarray) -> np.ndarray:
        """World points (3, N) sel (n,) in part i's frame (3, n) meters: R^T (p - t), summed left to right."""
        p = np.take(points, sel, axis=1)
        if self._pose_kind[i] == "identity":
            return p
        rt = self._part_R_t[i]  # (12, F): world_R_part entries 3 j + c, then t
        rt = rt[:, :1] if self._pose_kind[i] == "static" else np.take(rt, frame_index[sel], axis=1)  # (12, 1 or n)
        p -= rt[9:]
        local = np.empty_like(p)
        for c in range(3):
            np.multiply(rt[c], p[0], out=local[c])
            local[c] += rt[3 + c] * p[1]
            local[c] += rt[6 + c] * p[2]
        return local

    def _pixels_by_part(self, part: np.ndarray) -> dict[int, np.ndarray]:
        """Ascending pixel indices of each part that was hit: part index -> (n,)."""
        order = np.argsort(part.astype(np.uint8) if len(self.parts) < 256 else part, kind="stable")
        counts = np.bincount(part, minlength=len(self.parts))
        bounds = np.concatenate([[0], np.cumsum(counts)])
        return {i: order[bounds[i]:bounds[i + 1]] for i in range(len(self.parts)) if counts[i]}

    def _normal_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """World normal (3, T_all * F) and its dot with the light (T_all * F,) of every face of every part at every
        frame, column / row face * F + frame (face: Hits.face, into all parts' faces)."""
        F = self.num_frames
        part_of_face = self._face_part[:-1]
        normals = np.concatenate([p.mesh.face_normals for p in self.parts])  # (T_all, 3) part frames
        pose = self._stacked_poses[np.repeat(part_of_face, F), np.tile(np.arange(F), len(part_of_face))]
        normal = np.einsum("nij,nj->ni", pose[:, :3, :3], np.repeat(normals, F, axis=0))
        return np.ascontiguousarray(normal.T), normal @ LIGHT_DIRECTION
