"""Ray-casting renderer (trimesh meshes, embree through embreex): RGB, z-depth and instance ids.

Ray directions are (x, y, 1) in the camera frame, so the hit distance `tfar` is directly the
z-depth. Every embree scene is built once per renderer (never per frame or per render):

* the static parts (one pose for the whole episode) except the enclosure are merged into one
  world-frame scene, cast once for all rays of all frames;
* every moving part (arm links, a carried or pushed block) keeps its own scene in its local
  frame (cached on the part, so the arm's links are built once per process). The camera rays
  are moved into that frame instead of moving the mesh, all moving parts' rays in one batch,
  and a part only receives the rays inside its projected bounding box (1-pixel margin): for
  `render`'s pixel grid one rectangle per frame, cut out by slicing, not a mask over every ray;
* the enclosure (the room: a box that holds every other part at every frame, and every
  camera) is cast last and only for the rays that hit nothing else: a ray that starts inside a
  box leaves it behind everything the box holds, so no ray's nearest hit changes.

Shading is one vectorized pass over all pixels of all frames: world normals and their dot
with the light come from (face, frame) tables built once; only the blob-texture weights (the
nearest blob of each hit point: `BlobTexture.weight`, a grid lookup that returns cKDTree's answer
bit for bit, see textures.BlobTexture) and the hit points in moving parts' frames are per part; the
blob tint (`textures.tint`) is then one pass over all blob-textured pixels. Albedo (base color x
blob texture) times (ambient + diffuse * max(0, n . l)). Row gathers use np.take (fancy indexing
of (N, 3) rows is several times slower) and (N, 3) x (N,) products go one color channel at a time:
the same values, copied or computed element by element with the same operations.

Every value is computed with the same float operations, element for element, as the per-part
renderer this replaced, so depth, ids, RGB and tracks are bit-identical on
one host (tests/world/test_render_pinned.py, tests/world/test_renderer_paths.py). What a 64x64
render of 9 frames still costs (`python -m gem4d_lite.bench.rendering`, warm: the textures' grids
built): about a fifth in embree, a quarter in the texture weights (mostly the table's grid
lookup), the rest in numpy (ray set-up and merging, normals, hit points in part frames, tint).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from gem4d_lite.geometry.camera import pixel_grid, project, transform_points
from gem4d_lite.world.raycast import Hits, StaticScene, build_scene, is_box
from gem4d_lite.world.textures import BlobTexture, tint

LIGHT_DIRECTION = np.array([-0.35, -0.55, 1.0]) / np.linalg.norm([-0.35, -0.55, 1.0])
AMBIENT, DIFFUSE = 0.45, 0.6
ENCLOSURE_MARGIN = 1e-3  # meters: how far inside the enclosure box every other part and camera must stay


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
        self._build_scenes()
        self._local_dirs = self._pixel_directions()
        self._face_base = np.cumsum([0] + [len(p.mesh.faces) for p in parts])[:-1]  # (P,) offsets into _normals
        self._normals = np.concatenate([p.mesh.face_normals for p in parts])  # (sum T, 3) part frames
        self._colors = np.array([p.color for p in parts], dtype=np.float64)  # (P, 3)
        self._colors_in_unit_range = bool(np.all((self._colors >= 0.0) & (self._colors <= 1.0)))
        self._instance_ids = np.array([p.instance_id for p in parts], dtype=np.int16)  # (P,)
        identity = np.broadcast_to(np.eye(4), (self.num_frames, 4, 4))
        self._pose_kind = ["identity" if np.array_equal(self._stacked_poses[i], identity)
                           else "static" if i in self.static_parts else "moving" for i in range(len(parts))]
        self._normal_table, self._n_dot_l_table = self._normal_tables()

    def _build_scenes(self) -> None:
        """The embree scenes, once: the enclosure's, the other static parts' merged, the moving parts' own."""
        self._enclosure = self._find_enclosure()
        inner = [i for i in self.static_parts if i != self._enclosure]
        self._inner_scene = StaticScene(self.parts, inner, self.poses) if inner else None
        self._enclosure_scene = (StaticScene(self.parts, [self._enclosure], self.poses)
                                 if self._enclosure is not None else None)
        for i in self.moving_parts:
            self.parts[i].embree_scene()
        self._moving_poses = self._stacked_poses[self.moving_parts]  # (M, F, 4, 4) world_T_part
        self._moving_T_world = np.linalg.inv(self._moving_poses)  # (M, F, 4, 4) part_T_world
        self._moving_R_world = np.ascontiguousarray(self._moving_T_world[..., :3, :3])  # (M, F, 3, 3)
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
        dirs_world = np.einsum("nij,nj->ni", world_T_cam[frame_index, :3, :3], dirs_cam)
        pixel_x = dirs_cam[:, 0] * self.K[0, 0] + dirs_cam[:, 1] * self.K[0, 1] + self.K[0, 2]
        pixel_y = dirs_cam[:, 1] * self.K[1, 1] + self.K[1, 2]
        lo, hi = self._pixel_bounds(np.linalg.inv(world_T_cam))
        f = frame_index
        sel = [np.nonzero((pixel_x >= lo[m, f, 0]) & (pixel_x <= hi[m, f, 0]) & (pixel_y >= lo[m, f, 1])
                          & (pixel_y <= hi[m, f, 1]))[0] for m in range(len(self.moving_parts))]
        return self._cast(frame_index, dirs_world, world_T_cam, sel)

    def _cast(self, frame_index: np.ndarray, dirs_world: np.ndarray, world_T_cam: np.ndarray, sel: list[np.ndarray]
              ) -> Hits:
        """Nearest hits of the world rays from the camera centers of frames frame_index (N,) of world_T_cam (F, 4, 4)
        along dirs_world (N, 3); sel[m]: the rays (n_m,) that moving part self.moving_parts[m] may hit."""
        origins32 = np.take(world_T_cam[:, :3, 3].astype(np.float32), frame_index, axis=0)
        dirs32 = dirs_world.astype(np.float32)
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
            self._cast_moving(hits, sel, frame_index, world_T_cam[:, :3, 3], dirs_world)
        if enclosure_last:
            missed = np.nonzero(hits.part < 0)[0]
            if len(missed):
                self._enclosure_scene.cast(hits, np.take(origins32, missed, axis=0), np.take(dirs32, missed, axis=0),
                                           missed)
        return hits

    def _cast_moving(self, hits: Hits, sel: list[np.ndarray], frame_index: np.ndarray, centers: np.ndarray,
                     dirs_world: np.ndarray) -> None:
        """Move the rays sel[m] into moving part m's frame (all parts in one batch), cast them into the part's own
        scene and merge the hits, part after part."""
        counts = [len(s) for s in sel]
        rays = np.concatenate(sel)
        which = np.repeat(np.arange(len(sel)), counts)
        frames = frame_index[rays]
        M, F = len(sel), len(centers)
        R, t = self._moving_R_world.reshape(M * F, 3, 3), self._moving_T_world[..., :3, 3].reshape(M * F, 3)
        camera_local = np.einsum("nij,nj->ni", R, np.tile(centers, (M, 1))) + t  # (M*F, 3): each part, frame
        row = which * F + frames  # (part, frame) of each ray; np.take: row gathers several times faster than [row]
        o_local = np.take(camera_local, row, axis=0).astype(np.float32)  # every ray of a frame starts there
        d_local = np.einsum("nij,nj->ni", np.take(R, row, axis=0), np.take(dirs_world, rays, axis=0)).astype(np.float32)
        start = 0
        for m, i in enumerate(self.moving_parts):
            end = start + counts[m]
            if end > start:
                out = self.parts[i].embree_scene().run(o_local[start:end], d_local[start:end], output=1)
                hit = out["geomID"] >= 0
                hits.merge(sel[m][hit], out["tfar"][hit].astype(np.float64), out["primID"][hit].astype(np.int64), i)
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

    def _pixel_rays_near_parts(self, cam_T_world: np.ndarray) -> list[np.ndarray]:
        """For each moving part, render's rays (frame-major, row-major pixels) inside its projected bounding box:
        one rectangle per frame, (n_m,) ray indices."""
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
        rect = np.repeat(np.arange(count.size), count)  # the rectangle of each selected ray, in order
        k = np.arange(rect.size) - start[rect]  # row-major position inside its rectangle
        w = width.ravel()[rect]
        rays = first.ravel()[rect] + (k // w) * W + k % w
        return np.split(rays, np.cumsum(count.reshape(len(self.moving_parts), F).sum(1))[:-1])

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
        dirs_world = np.empty((F, pixels, 3))
        for f in range(F):
            np.einsum("nij,nj->ni", np.broadcast_to(world_T_cam[f, :3, :3], (pixels, 3, 3)), self._local_dirs,
                      out=dirs_world[f])
        frame_index = np.repeat(np.arange(F), pixels)
        hits = self._cast(frame_index, dirs_world.reshape(-1, 3), world_T_cam,
                          self._pixel_rays_near_parts(np.linalg.inv(world_T_cam)))
        if np.any(hits.part < 0):
            raise RuntimeError("a camera ray left the scene: the room box must enclose the camera")
        points_world = np.empty((F, pixels, 3))  # camera center + depth * direction, one coordinate at a time
        for c in range(3):
            np.multiply(hits.depth.reshape(F, pixels), dirs_world[..., c], out=points_world[..., c])
            points_world[..., c] += world_T_cam[:, None, c, 3]
        rgb = self._shade(hits, frame_index, points_world.reshape(-1, 3), dirs_world.reshape(-1, 3))
        np.clip(rgb, 0, 1, out=rgb)
        rgb *= 255
        rgb += 0.5
        return RenderedFrames(
            rgb=rgb.astype(np.uint8).reshape(F, H, W, 3),
            depth=hits.depth.astype(np.float32).reshape(F, H, W),
            instance=self._instance_ids[hits.part].reshape(F, H, W),
        )

    # ------------------------------------------------------------------ shading
    def _shade(self, hits: Hits, frame_index: np.ndarray, points_world: np.ndarray, dirs_world: np.ndarray
               ) -> np.ndarray:
        """Linear RGB (N, 3), [0, 1] before clipping, of the hits: albedo * (ambient + diffuse * max(0, n . l)), n
        turned toward the camera."""
        groups = self._pixels_by_part(hits.part)
        row = (self._face_base[hits.part] + hits.face) * self.num_frames + frame_index  # into the normal tables
        normal = np.take(self._normal_table, row, axis=0)  # (N, 3) world
        facing = np.einsum("ni,ni->n", normal, dirs_world) > 0
        n_dot_l = self._n_dot_l_table[row]
        n_dot_l = np.where(facing, -n_dot_l, n_dot_l)  # the normal flipped toward the camera
        for sel in groups.values():
            if len(sel) == 1:  # numpy's (1, 3) @ (3,) rounds differently from its (n, 3) @ (3,): keep those bits
                n_dot_l[sel] = np.where(facing[sel, None], -normal[sel], normal[sel]) @ LIGHT_DIRECTION
        light = AMBIENT + DIFFUSE * np.clip(n_dot_l, 0.0, None)
        albedo = np.take(self._colors, hits.part, axis=0)  # (N, 3): the untextured parts' albedo
        weight = np.zeros(len(hits.part))  # blob-texture weights; tint(color, 0) is the color itself
        blob_rows, other = [], []
        for i, sel in groups.items():
            texture = self.parts[i].texture
            if isinstance(texture, BlobTexture):  # tinted below, all blob-textured parts at once
                weight[sel] = texture.weight(self._local_points(i, sel, frame_index, points_world))
                blob_rows.append(sel)
            elif texture is not None:
                other.append((i, sel))
        if blob_rows:
            if self._colors_in_unit_range:  # tint(base, 0) = clip(base * 1.0) = base: tint every pixel at once
                albedo = tint(albedo, weight)
            else:
                rows = np.concatenate(blob_rows)
                albedo[rows] = tint(np.take(albedo, rows, axis=0), weight[rows])
        for i, sel in other:
            albedo[sel] = self.parts[i].texture.albedo(self._local_points(i, sel, frame_index, points_world),
                                                       self.parts[i].color)
        for c in range(3):  # albedo *= light[:, None], one channel at a time (faster, the same bits)
            albedo[:, c] *= light
        return albedo

    def _local_points(self, i: int, sel: np.ndarray, frame_index: np.ndarray, points_world: np.ndarray) -> np.ndarray:
        """Hit points sel (n,) in part i's frame (n, 3) meters."""
        pose = self.poses[self.parts[i].name]
        points = np.take(points_world, sel, axis=0)
        if self._pose_kind[i] == "identity":
            return points
        if self._pose_kind[i] == "static":
            return np.einsum("nji,nj->ni", np.broadcast_to(pose[0, :3, :3], (len(sel), 3, 3)),
                             points - pose[0, :3, 3])
        pose = np.take(pose, frame_index[sel], axis=0)
        return np.einsum("nji,nj->ni", pose[:, :3, :3], points - pose[:, :3, 3])

    def _pixels_by_part(self, part: np.ndarray) -> dict[int, np.ndarray]:
        """Ascending pixel indices of each part that was hit: part index -> (n,)."""
        order = np.argsort(part.astype(np.uint8 if len(self.parts) < 256 else np.int64), kind="stable")
        counts = np.bincount(part, minlength=len(self.parts))
        bounds = np.concatenate([[0], np.cumsum(counts)])
        return {i: order[bounds[i]:bounds[i + 1]] for i in range(len(self.parts)) if counts[i]}

    def _normal_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """World normal (T_all * F, 3) and its dot with the light (T_all * F,) of every face of every part at every
        frame, row (face_base[part] + face) * F + frame."""
        F = self.num_frames
        part_of_face = np.repeat(np.arange(len(self.parts)), [len(p.mesh.faces) for p in self.parts])
        pose = self._stacked_poses[np.repeat(part_of_face, F), np.tile(np.arange(F), len(part_of_face))]
        normal = np.einsum("nij,nj->ni", pose[:, :3, :3], np.repeat(self._normals, F, axis=0))
        return normal, normal @ LIGHT_DIRECTION
