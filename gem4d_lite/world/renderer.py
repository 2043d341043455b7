"""Ray-casting renderer (trimesh meshes, embree through embreex): RGB, z-depth and instance ids.

Ray directions are (x, y, 1) in the camera frame, so the hit distance `tfar` is directly the
z-depth. Every embree scene is built once per renderer (never per frame or per render):

* the static parts (one pose for the whole episode) except the enclosure are merged into one
  world-frame scene, cast once for all rays of all frames;
* every moving part (arm links, a carried or pushed block) keeps its own scene in its local
  frame (cached on the part). The camera rays are moved into that frame instead of moving the
  mesh, all moving parts' rays in one batch, and a part only receives the rays inside the polygon
  that bounds its projected bounding box along 8 directions (1-pixel margin): one run of ray
  indices per pixel row, cut out by index arithmetic (`raycast.rays_in_polygons`);
* the enclosure (the room: a box that holds every other part at every frame, and every
  camera) is cast last and only for the rays that hit nothing else: a ray that starts inside a
  box leaves it behind everything the box holds, so no ray's nearest hit changes.

Per-ray vectors are stored by coordinate, (3, N) arrays: a coordinate is one contiguous row, so
an update is a few whole-row numpy passes; embree gets (N, 3) float32 copies, written column by
column. A hit is its depth and its face's index into all parts' faces concatenated (`Hits.face`),
which indexes the per-(face, frame, side) tables built once per renderer: the world normal and
ambient + diffuse * max(0, n . l) for either side of the face. Shading is vectorized over all
pixels of all frames: the pixels are sorted by part once, the hit points moved into their parts'
frames in one pass, and each texture asked once about one contiguous slice (`BlobTexture.weight`:
the nearest blob, cKDTree's answer bit for bit). Albedo (base color x blob texture,
`textures.tint_rows`) times the light.

Every value is computed with the same float operations, element for element, as the per-part
renderer this replaced, so depth, ids, RGB and tracks are bit-identical on one host
(tests/world/test_render_pinned.py, tests/world/test_renderer_paths.py). In particular a 3-term
dot product is written out in the order numpy's einsum sums it ((p0 + p2) + p1, `_dot3`) or
left to right, whichever the replaced code used. Cost of a 64x64 render of 9 frames:
`python -m gem4d_lite.bench.rendering`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from gem4d_lite.geometry.camera import pixel_grid, transform_points
from gem4d_lite.world.raycast import (BOUND_DIRECTIONS, Hits, StaticScene, build_scene, inside_box, is_box,
                                     projected_bounds, rays_in_polygons)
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
        self._normal_table, self._light_table = self._normal_tables()
        R_t = np.concatenate([self._stacked_poses[..., :3, :3].reshape(len(parts), -1, 9),
                              self._stacked_poses[..., :3, 3]], axis=2)  # (P, F, 12)
        self._R_t_table = np.ascontiguousarray(R_t.reshape(-1, 12).T)  # (12, P*F), column part * F + frame
        eye = np.eye(4)
        unmoved = [i for i in range(len(parts)) if np.all(self._stacked_poses[i] == eye)]  # world frame = part frame
        self._identity_count = len(unmoved)
        self._part_order = unmoved + [i for i in range(len(parts)) if i not in unmoved]  # shading's part order
        self._part_rank = np.argsort(self._part_order).astype(np.uint8 if len(parts) < 256 else np.int64)

    def _build_scenes(self) -> None:
        """The embree scenes, once: the enclosure's, the other static parts' merged, the moving parts' own."""
        self._enclosure = self._find_enclosure()
        if self._enclosure is not None:
            self._enclosure_T_world = np.linalg.inv(self._stacked_poses[self._enclosure, 0])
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
            others = transform_points(np.linalg.inv(self._stacked_poses[e, 0]), np.delete(world_corners, e, axis=0))
            if is_box(self.parts[e].mesh) and inside_box(others, *self._bounds[e], ENCLOSURE_MARGIN):
                return e
        return None

    def _cameras_inside_enclosure(self, world_T_cam: np.ndarray) -> bool:
        """Whether every camera center of world_T_cam (F, 4, 4) lies ENCLOSURE_MARGIN inside the enclosure."""
        centers = transform_points(self._enclosure_T_world, world_T_cam[:, :3, 3])
        return inside_box(centers, *self._bounds[self._enclosure], ENCLOSURE_MARGIN)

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
        bounds = np.cumsum([0] + [len(s) for s in sel])  # part m's rays: bounds[m]:bounds[m + 1] of the batch
        rays, row = np.concatenate(sel), np.concatenate(rows)
        M, F = len(sel), len(centers)
        r, t = self._moving_R_rows, self._moving_T_world[..., :3, 3].reshape(M * F, 3)
        c = np.tile(centers.T, M)  # (3, M*F): the camera center of each (part, frame)
        camera_local = np.empty((M * F, 3), np.float32)  # each (part, frame)'s camera center in the part's frame
        for i in range(3):  # part_R_world @ c + t, as np.einsum("nij,nj->ni") sums it
            camera_local[:, i] = _dot3(r[3 * i], r[3 * i + 1], r[3 * i + 2], c[0], c[1], c[2]) + t[:, i]
        o_local = np.take(camera_local, row, axis=0)  # every ray of a frame starts there
        r = np.take(self._moving_R_rows, row, axis=1)  # (9, n): each ray's part_R_world
        d = np.take(dirs_world, rays, axis=1)  # (3, n)
        d_local = np.empty((len(rays), 3), np.float32)
        for i in range(3):  # part_R_world @ d, as np.einsum("nij,nj->ni") sums it
            d_local[:, i] = _dot3(r[3 * i], r[3 * i + 1], r[3 * i + 2], d[0], d[1], d[2])
        for m, i in enumerate(self.moving_parts):
            start, end = bounds[m], bounds[m + 1]
            if end > start:
                out = self.parts[i].embree_scene().run(o_local[start:end], d_local[start:end], output=1)
                hits.merge(sel[m], out["tfar"], out["primID"], self._face_base[i])

    def _pixel_bounds(self, cam_T_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`raycast.projected_bounds` of the moving parts' bounding boxes: lo, hi (M, F, D) pixels."""
        return projected_bounds(cam_T_world[None] @ self._moving_poses, self._moving_corners[:, None], self.K)

    def _pixel_rays_near_parts(self, cam_T_world: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """For each moving part m, render's rays (frame-major, row-major pixels) inside the polygon of its projected
        bounding box's bounds (`raycast.rays_in_polygons`: a run of ray indices per pixel row, no mask over every
        ray): (n_m,) ray indices, and their (part, frame) rows m * F + frame (n_m,)."""
        M, F = len(self.moving_parts), self.num_frames
        lo, hi = (b.reshape(-1, len(BOUND_DIRECTIONS)) for b in self._pixel_bounds(cam_T_world))  # part-major, frame
        rays, rect = rays_in_polygons(lo, hi, np.tile(np.arange(F), M), self.width, self.height)
        cut = np.searchsorted(rect, np.arange(1, M) * F)  # rect is ascending: part m's rays are rows m F ... m F + F-1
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
        # embree's (N, 3) float32 copies, column by column (~4x faster than numpy's copy of a whole transpose)
        dirs32 = np.empty((F * pixels, 3), np.float32)
        origins32 = np.empty((F * pixels, 3), np.float32)  # each frame's camera center, for all its pixels
        centers32 = centers.astype(np.float32)
        for c in range(3):
            dirs32[:, c] = dirs[c]
            origins32[:, c].reshape(F, pixels)[...] = centers32[:, c, None]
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
        for c in range(3):  # column by column, as dirs32 above; truncation toward zero, as astype(np.uint8)
            rgb[:, c] = albedo[c]
        return RenderedFrames(rgb=rgb.reshape(F, H, W, 3), depth=hits.depth.astype(np.float32).reshape(F, H, W),
                              instance=self._instance_ids[hits.part].reshape(F, H, W))

    # ------------------------------------------------------------------ shading
    def _shade(self, hits: Hits, frame_index: np.ndarray, points: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Linear RGB (3, N), [0, 1] before clipping, of the hits at world points (3, N) along dirs (3, N):
        albedo * (ambient + diffuse * max(0, n . l)), n turned toward the camera."""
        order, bounds = self._pixels_by_part(hits.part)
        row = hits.face * (2 * self.num_frames)
        row += 2 * frame_index  # (N,) face * 2F + 2 frame: into the (face, frame, side) tables
        normal = np.take(self._normal_table, row, axis=1)  # (3, N) world
        facing = _dot3(normal[0], normal[1], normal[2], dirs[0], dirs[1], dirs[2]) > 0
        row += facing  # + 1 where the camera sees the back of the normal: there n . l is taken with -n
        light = np.take(self._light_table, row)  # (N,) ambient + diffuse * max(0, n . l)
        for k in np.flatnonzero(np.diff(bounds) == 1):  # numpy's (1, 3) @ (3,) rounds differently from the
            sel = order[bounds[k]:bounds[k] + 1]           # (n, 3) @ (3,) that built the table: keep those bits
            n = normal[:, sel].T
            n_dot_l = np.maximum(np.where(facing[sel, None], -n, n) @ LIGHT_DIRECTION, 0.0)
            light[sel] = n_dot_l * DIFFUSE + AMBIENT
        albedo = np.take(self._colors.T, hits.part, axis=1)  # (3, N): the untextured parts' albedo
        weight, other = self._texture_lookups(order, bounds, hits.part, frame_index, points)
        if weight is not None:
            if self._colors_in_unit_range:  # tint(base, 0) = clip(base * 1.0) = base: tint every pixel at once
                albedo = tint_rows(albedo, weight)
            else:
                rows = np.concatenate([order[bounds[k]:bounds[k + 1]] for k, i in enumerate(self._part_order)
                                       if isinstance(self.parts[i].texture, BlobTexture)])
                albedo[:, rows] = tint_rows(np.take(albedo, rows, axis=1), weight[rows])
        for sel, rgb in other:
            albedo[:, sel] = rgb.T
        albedo *= light
        return albedo

    def _texture_lookups(self, order: np.ndarray, bounds: np.ndarray, part: np.ndarray, frame_index: np.ndarray,
                         points: np.ndarray) -> tuple[np.ndarray | None, list[tuple[np.ndarray, np.ndarray]]]:
        """The textures' answers for the hits at world points (3, N): blob-texture weights (N,) (0 where a part has
        no blob texture; None if no pixel has one), and (pixels (n,), albedo (n, 3)) of each other texture.
        order, bounds: `_pixels_by_part`; part, frame_index: (N,) of each pixel.

        All points are put in part order and moved into their parts' frames in one pass (`_local_points`); each
        texture is then asked about one contiguous slice of them, once."""
        local = self._local_points(order, bounds, part, frame_index, points)  # (3, N) part frames, part order
        weight = np.zeros(len(order))  # part order; tint(color, 0) is the color itself
        blob, other = False, []
        for i, s, e in zip(self._part_order, bounds[:-1], bounds[1:]):
            texture = self.parts[i].texture
            if e == s or texture is None:
                continue
            if isinstance(texture, BlobTexture):
                weight[s:e] = texture.weight(local[:, s:e].T)
                blob = True
            else:
                other.append((order[s:e], texture.albedo(np.ascontiguousarray(local[:, s:e].T), self.parts[i].color)))
        if not blob:
            return None, other
        out = np.empty_like(weight)
        out[order] = weight  # back to pixel order
        return out, other

    def _local_points(self, order: np.ndarray, bounds: np.ndarray, part: np.ndarray, frame_index: np.ndarray,
                      points: np.ndarray) -> np.ndarray:
        """World points (3, N), taken in part order (order, bounds: `_pixels_by_part`), each in its part's frame
        (3, N) meters: R^T (p - t), summed left to right. The parts posed by the identity come first in that order
        and keep their points; all the others' pixels are one slice, moved in one pass with each pixel's
        (part, frame) column of the pose table (part, frame: (N,) of each pixel)."""
        local = np.take(points, order, axis=1)
        s = bounds[self._identity_count]
        if s == len(order):
            return local
        tail = order[s:]
        column = np.take(part, tail).astype(np.intp)
        column *= self.num_frames
        column += np.take(frame_index, tail)
        rt = np.take(self._R_t_table, column, axis=1)  # (12, n): world_R_part entries 3 j + c, then t
        p = local[:, s:]
        p -= rt[9:]
        moved = np.empty_like(p)
        for c in range(3):
            np.multiply(rt[c], p[0], out=moved[c])
            moved[c] += rt[3 + c] * p[1]
            moved[c] += rt[6 + c] * p[2]
        local[:, s:] = moved
        return local

    def _pixels_by_part(self, part: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel indices (N,) sorted by part, in the order `_part_order` (ascending within a part), and the bounds
        (P + 1,) of each part's run in them: part _part_order[k] is order[bounds[k]:bounds[k + 1]]."""
        key = np.take(self._part_rank, part)  # (N,) each pixel's part's place in _part_order
        order = np.argsort(key, kind="stable")  # uint8 keys: a radix sort
        return order, np.searchsorted(np.take(key, order), np.arange(len(self.parts) + 1))

    def _normal_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """World normal (3, T_all * 2F) of every face of every part at every frame, and ambient + diffuse *
        max(0, n . l) with that normal (T_all * 2F,) and with its opposite (the next entry): column face * 2F +
        2 frame (+ 1: the opposite; the normal's columns are doubled to match) (face: Hits.face)."""
        F = self.num_frames
        part_of_face = self._face_part[:-1]
        normals = np.concatenate([p.mesh.face_normals for p in self.parts])  # (T_all, 3) part frames
        pose = self._stacked_poses[np.repeat(part_of_face, F), np.tile(np.arange(F), len(part_of_face))]
        normal = np.einsum("nij,nj->ni", pose[:, :3, :3], np.repeat(normals, F, axis=0))
        n_dot_l = normal @ LIGHT_DIRECTION
        light = np.maximum(np.stack([n_dot_l, -n_dot_l], axis=1), 0.0) * DIFFUSE + AMBIENT  # (T_all * F, 2)
        return np.ascontiguousarray(np.repeat(normal, 2, axis=0).T), light.ravel()
