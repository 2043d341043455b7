"""Pixel losses cannot pin correspondences down: the paper's first lesson, rendered for real.

Paper Eq. 1 maps (D, R, T, dX) to one observable, the pixel motion. Different scenes can
therefore produce the same frames. Each function here renders two configurations A and B of
a small tabletop with the package's renderer and returns both videos together with their
TRUE point tracks (surface points fixed in their part's frame, carried by the part's pose and
projected, as in `world.tracks`):

- `scale_ambiguity_pair`: B is A with every length multiplied by `scale` (meshes, texture
  blobs, object and camera positions). Eq. 1 is invariant under (D, T, dX) -> s (D, T, dX),
  so the frames and the pixel tracks are the same while every depth and every 3D point differ.
- `textureless_slide_pair`: a uniformly colored conveyor belt that runs from wall to wall
  slides along itself in B and stands still in A. Nothing in the image changes, yet the belt's
  points move by many pixels.
- `aperture_pair`: a striped floor moves perpendicular to its stripes in A and diagonally in
  B; both show the same frames (only the motion across the stripes is visible: the aperture
  problem), while the tracks differ by the motion along the stripes.

`pixel_loss` and `correspondence_error` measure how alike two videos and two sets of tracks are.
With `textured=True`, the belt (or `stripes=False`, the floor) carries blobs: the control that
shows the same motion IS visible on a textured surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from gem4d_lite.geometry.camera import intrinsics_from_fov, look_at, transform_points
from gem4d_lite.geometry.correspondence import correspond, relative_camera_motion, scene_flow_in_camera
from gem4d_lite.world import assets, textures
from gem4d_lite.world.camera_motion import CameraMotion, camera_trajectory
from gem4d_lite.world.renderer import EpisodeRenderer, RenderPart
from gem4d_lite.world.tracks import TABLE_REGION, compute_tracks

WIDTH = HEIGHT = 64
FOV_Y_DEG = 50.0
BELT_WIDTH = 0.16  # meters (y extent of the conveyor belt)
BELT_LENGTH = 4.0  # meters: longer than the room (3 m), so its ends are hidden behind the walls
BELT_THICKNESS = 0.01
STATIC_EYE = np.array([0.0, -0.42, 0.5])  # camera of the slide and aperture pairs (world meters)
STATIC_TARGET = np.array([0.0, 0.05, 0.0])


@dataclass
class AmbiguityPair:
    """Two configurations A and B of one scene, their renders and their exact tracks.

    Shapes: F frames, H x W pixels, P track points. Pixels are (u, v), depths z in meters.
    """

    name: str
    description: str
    rgb_a: np.ndarray  # (F, H, W, 3) uint8
    rgb_b: np.ndarray  # (F, H, W, 3) uint8
    depth_a: np.ndarray  # (F, H, W) float32 meters
    depth_b: np.ndarray  # (F, H, W) float32 meters
    tracks_a: np.ndarray  # (F, P, 2) float32 pixels
    tracks_b: np.ndarray  # (F, P, 2) float32 pixels
    visible_a: np.ndarray  # (F, P) bool
    visible_b: np.ndarray  # (F, P) bool
    points_a: np.ndarray  # (F, P, 3) world meters
    points_b: np.ndarray  # (F, P, 3) world meters
    track_owner: np.ndarray  # (P,) str: the part each track point is fixed to
    K: np.ndarray  # (3, 3), the same for A and B
    world_T_cam_a: np.ndarray  # (F, 4, 4)
    world_T_cam_b: np.ndarray  # (F, 4, 4)
    params: dict = field(default_factory=dict)

    @property
    def visible(self) -> np.ndarray:
        """(F, P) bool: visible in both configurations."""
        return self.visible_a & self.visible_b

    def pixel_loss(self) -> float:
        """Mean squared RGB difference of the two videos, in [0, 1] units."""
        return pixel_loss(self.rgb_a, self.rgb_b)

    def correspondence_error(self, owner: str | None = None) -> float:
        """Mean pixel distance between the two configurations' tracks (visible in both; one owner if given)."""
        mask = self.visible
        if owner is not None:
            mask = mask & (self.track_owner == owner)[None]
        return correspondence_error(self.tracks_a, self.tracks_b, mask)

    def eq1_tracks(self, which: str, frame: int) -> np.ndarray:
        """Eq. 1 applied to every track of configuration `which` ("a" or "b") from `frame` to `frame` + 1.

        Uses that configuration's true geometry: the z-depth of each track point in camera t,
        the relative camera motion (R, T) and the scene flow dX. Returns pixels (P, 2) that match
        the configuration's own tracks at `frame` + 1 (to float32 rounding), whichever video it shows.
        """
        if which not in ("a", "b"):
            raise ValueError(f"which must be 'a' or 'b', got {which!r}")
        points, cams, tracks = (getattr(self, f"{n}_{which}") for n in ("points", "world_T_cam", "tracks"))
        if not 0 <= frame < len(cams) - 1:
            raise IndexError(f"frame {frame} out of range: Eq. 1 needs frames t and t+1, t in [0, {len(cams) - 2}]")
        depth = transform_points(np.linalg.inv(cams[frame]), points[frame])[:, 2]
        R, T = relative_camera_motion(cams[frame], cams[frame + 1])
        dX = scene_flow_in_camera(points[frame], points[frame + 1], cams[frame + 1])
        return correspond(tracks[frame].astype(np.float64), depth, self.K, R, T, dX)[0]


# ----------------------------------------------------------------------------- measures


def pixel_loss(rgb_a: np.ndarray, rgb_b: np.ndarray) -> float:
    """Mean squared error of two uint8 videos (..., H, W, 3) after mapping intensities to [0, 1]."""
    a, b = np.asarray(rgb_a), np.asarray(rgb_b)
    if a.shape != b.shape:
        raise ValueError(f"rgb_a {a.shape} and rgb_b {b.shape} must have one shape")
    return float(np.mean(((a.astype(np.float64) - b.astype(np.float64)) / 255.0) ** 2))


def correspondence_error(tracks_a: np.ndarray, tracks_b: np.ndarray, visible: np.ndarray | None = None) -> float:
    """Mean distance in pixels between two tracks (F, P, 2) over the entries where `visible` (F, P) is true.

    Raises ValueError when no entry is visible (a mean over nothing is not zero).
    """
    a, b = np.asarray(tracks_a, dtype=np.float64), np.asarray(tracks_b, dtype=np.float64)
    if a.shape != b.shape or a.shape[-1] != 2:
        raise ValueError(f"tracks must both be (..., P, 2), got {a.shape} and {b.shape}")
    mask = np.ones(a.shape[:-1], dtype=bool) if visible is None else np.asarray(visible, dtype=bool)
    if mask.shape != a.shape[:-1]:
        raise ValueError(f"visible must have shape {a.shape[:-1]}, got {mask.shape}")
    if not mask.any():
        raise ValueError("correspondence_error: no track entry is visible")
    return float(np.linalg.norm(a - b, axis=-1)[mask].mean())


# ----------------------------------------------------------------------------- scenes


@dataclass
class _Scene:
    """What the renderer needs, plus track points in their parts' frames."""

    parts: list[RenderPart]
    poses: dict[str, np.ndarray]  # name -> (F, 4, 4) world_T_part
    world_T_cam: np.ndarray  # (F, 4, 4)
    track_local: np.ndarray  # (P, 3) meters, in the owner's frame
    track_part: np.ndarray  # (P,) index into parts


@dataclass
class _Rendered:
    rgb: np.ndarray
    depth: np.ndarray
    tracks: np.ndarray
    visible: np.ndarray
    points: np.ndarray


def _render(scene: _Scene, K: np.ndarray) -> _Rendered:
    renderer = EpisodeRenderer(scene.parts, scene.poses, K, WIDTH, HEIGHT)
    frames = renderer.render(scene.world_T_cam)
    tracks, visible, points = compute_tracks(scene.track_local, scene.track_part, renderer, scene.world_T_cam)
    return _Rendered(frames.rgb, frames.depth, tracks, visible, points)


def _translation(xyz, num_frames: int) -> np.ndarray:
    """(F, 4, 4) poses with identity rotation and translations xyz (F, 3) or (3,)."""
    poses = np.repeat(np.eye(4)[None], num_frames, 0)
    poses[:, :3, 3] = np.broadcast_to(np.asarray(xyz, dtype=np.float64), (num_frames, 3))
    return poses


def _static_camera(num_frames: int) -> np.ndarray:
    return np.repeat(look_at(STATIC_EYE, STATIC_TARGET)[None], num_frames, 0)


def _room_and_table(rng: np.random.Generator, table: bool = True) -> list[RenderPart]:
    room = assets.room_mesh()
    parts = [RenderPart("room", 0, room, assets.FIXED_COLORS["room"],
                        textures.make_blob_texture(room, rng, 0.05, density=0.05, contrast=0.35))]
    if table:
        mesh = assets.table_mesh()
        parts.append(RenderPart("table", 1, mesh, assets.FIXED_COLORS["table"],
                                textures.make_blob_texture(mesh, rng, 0.013, density=0.035, contrast=0.7)))
    return parts


def _table_points(rng: np.random.Generator, n: int) -> np.ndarray:
    (x0, x1), (y0, y1) = TABLE_REGION
    return np.stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), np.zeros(n)], -1)


def _surface_points(mesh: trimesh.Trimesh, rng: np.random.Generator, n: int) -> np.ndarray:
    points, _ = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(2**31)))
    return np.asarray(points, dtype=np.float64)


def _block_scene(num_frames: int, seed: int, num_tracks: int) -> _Scene:
    """Room, textured table, a static red block and a blue block sliding toward it; an orbiting camera."""
    rng = np.random.default_rng([seed, 7001])
    parts = _room_and_table(rng)
    block = assets.block_mesh()
    for name, color, iid in (("red_block", "red", 2), ("blue_block", "blue", 3)):
        parts.append(RenderPart(name, iid, block, assets.PALETTE[color],
                                textures.make_blob_texture(block, rng, 0.008, density=0.07)))
    s = np.linspace(0.0, 1.0, num_frames)[:, None]
    poses = {
        "room": _translation((0, 0, 0), num_frames),
        "table": _translation((0, 0, 0), num_frames),
        "red_block": _translation((-0.08, 0.10, 0.0), num_frames),
        "blue_block": _translation(np.array([0.12, 0.0, 0.0]) + s * np.array([-0.08, 0.05, 0.0]), num_frames),
    }
    world_T_cam = camera_trajectory(rng, num_frames, CameraMotion())
    n_table = num_tracks // 2
    n_red = (num_tracks - n_table) // 2
    local = np.concatenate([_table_points(rng, n_table), _surface_points(block, rng, n_red),
                            _surface_points(block, rng, num_tracks - n_table - n_red)])
    owner = np.concatenate([np.full(n_table, 1), np.full(n_red, 2), np.full(num_tracks - n_table - n_red, 3)])
    return _Scene(parts, poses, world_T_cam, local, owner)


def _scaled(scene: _Scene, scale: float) -> _Scene:
    """The same scene with every length multiplied by `scale` about the world origin.

    Meshes, blob centers and radii, part and camera translations and the track points all scale;
    rotations do not. Shading uses face normals and a fixed light direction, so it is unchanged.
    """
    parts = []
    for p in scene.parts:
        mesh = p.mesh.copy()
        mesh.apply_scale(scale)
        texture = None if p.texture is None else textures.BlobTexture(
            p.texture.centers * scale, p.texture.amplitudes.copy(), p.texture.radius * scale)
        parts.append(RenderPart(p.name, p.instance_id, mesh, p.color, texture))

    def scale_translation(poses: np.ndarray) -> np.ndarray:
        out = poses.copy()
        out[..., :3, 3] *= scale
        return out

    return _Scene(parts, {n: scale_translation(P) for n, P in scene.poses.items()},
                  scale_translation(scene.world_T_cam), scene.track_local * scale, scene.track_part.copy())


def _pair(name: str, description: str, scene_a: _Scene, scene_b: _Scene, K: np.ndarray, params: dict
          ) -> AmbiguityPair:
    a, b = _render(scene_a, K), _render(scene_b, K)
    owner = np.array([scene_a.parts[i].name for i in scene_a.track_part])
    return AmbiguityPair(name, description, a.rgb, b.rgb, a.depth, b.depth, a.tracks, b.tracks, a.visible,
                         b.visible, a.points, b.points, owner, K, scene_a.world_T_cam, scene_b.world_T_cam, params)


def _check_frames(num_frames: int) -> None:
    if not isinstance(num_frames, (int, np.integer)) or num_frames < 2:
        raise ValueError(f"num_frames must be an integer >= 2, got {num_frames!r}")


# ----------------------------------------------------------------------------- the pairs


def scale_ambiguity_pair(scale: float = 2.0, num_frames: int = 4, seed: int = 0, num_tracks: int = 96
                         ) -> AmbiguityPair:
    """A textured table, two blocks (one sliding), an orbiting camera (A); the same scene scaled by `scale` (B).

    Expect: rgb_b == rgb_a (exactly for a power-of-two scale, where float32 ray casting commutes
    with the scaling; otherwise up to one intensity level on a handful of edge pixels),
    depth_b == scale * depth_a, tracks_b == tracks_a, points_b == scale * points_a: the same
    video from a scene twice as large, twice as far, whose camera and block move twice as far.
    """
    scale = float(scale)
    if not (np.isfinite(scale) and scale > 0.0):
        raise ValueError(f"scale must be a finite positive number, got {scale}")
    _check_frames(num_frames)
    scene_a = _block_scene(num_frames, seed, num_tracks)
    K = intrinsics_from_fov(WIDTH, HEIGHT, FOV_Y_DEG)
    return _pair("scale", f"every length x {scale:g} (meshes, textures, object and camera positions)",
                 scene_a, _scaled(scene_a, scale), K, {"scale": scale, "seed": seed})


def _belt_scene(num_frames: int, seed: int, num_tracks: int, speed: float, textured: bool,
                moving_camera: bool) -> _Scene:
    """Room, textured table, a red block and a conveyor belt along x that slides `speed` m per frame."""
    rng = np.random.default_rng([seed, 7002])
    parts = _room_and_table(rng)
    block = assets.block_mesh()
    belt = trimesh.creation.box(extents=(BELT_LENGTH, BELT_WIDTH, BELT_THICKNESS))
    belt.apply_translation((0, 0, BELT_THICKNESS / 2))
    belt_texture = textures.make_blob_texture(belt, rng, 0.012, density=0.07)  # drawn either way: same tracks
    block_texture = textures.make_blob_texture(block, rng, 0.008, density=0.07)
    parts += [RenderPart("belt", 2, belt, assets.PALETTE["green"], belt_texture if textured else None),
              RenderPart("red_block", 3, block, assets.PALETTE["red"], block_texture)]
    x = speed * np.arange(num_frames)
    poses = {
        "room": _translation((0, 0, 0), num_frames),
        "table": _translation((0, 0, 0), num_frames),
        "belt": _translation(np.stack([x, np.zeros_like(x), np.zeros_like(x)], -1), num_frames),
        "red_block": _translation((0.1, 0.16, 0.0), num_frames),
    }
    world_T_cam = (camera_trajectory(rng, num_frames, CameraMotion()) if moving_camera
                   else _static_camera(num_frames))
    n_belt = num_tracks // 2
    n_table = num_tracks - n_belt
    on_belt = np.stack([rng.uniform(-0.3, 0.3, n_belt), rng.uniform(-0.45, 0.45, n_belt) * BELT_WIDTH,
                        np.full(n_belt, BELT_THICKNESS)], -1)
    table = _table_points(rng, 4 * n_table)
    table = table[np.abs(table[:, 1]) > BELT_WIDTH / 2 + 0.005][:n_table]  # not under the belt
    local = np.concatenate([on_belt, table])
    owner = np.concatenate([np.full(n_belt, 2), np.full(len(table), 1)])
    return _Scene(parts, poses, world_T_cam, local, owner)


def textureless_slide_pair(shift: float = 0.05, num_frames: int = 4, seed: int = 0, num_tracks: int = 96,
                           textured: bool = False, moving_camera: bool = False) -> AmbiguityPair:
    """A uniform green conveyor belt standing still (A) or sliding `shift` meters per frame along itself (B).

    The belt runs through the room's walls, so its ends are never seen; its top is one flat,
    uniformly colored face, so sliding it along its length changes no pixel: pixel_loss == 0
    while the belt's tracks in B drift by about f * shift / depth pixels per frame. With
    `textured=True` the belt carries blobs and the same motion becomes visible (the control).
    `moving_camera` lets the camera orbit (the frames still agree between A and B).
    """
    if not np.isfinite(shift):
        raise ValueError(f"shift must be finite, got {shift}")
    if abs(shift) * (num_frames - 1) > (BELT_LENGTH - assets.ROOM_EXTENT[0]) / 2:
        raise ValueError(f"the belt's end would enter the room: |shift| * (num_frames - 1) must stay below "
                         f"{(BELT_LENGTH - assets.ROOM_EXTENT[0]) / 2} m")
    _check_frames(num_frames)
    K = intrinsics_from_fov(WIDTH, HEIGHT, FOV_Y_DEG)
    scene_a = _belt_scene(num_frames, seed, num_tracks, 0.0, textured, moving_camera)
    scene_b = _belt_scene(num_frames, seed, num_tracks, shift, textured, moving_camera)
    kind = "textured" if textured else "uniform"
    return _pair("textureless_slide" if not textured else "textured_slide",
                 f"{kind} belt: still (A) vs sliding {shift:g} m per frame along itself (B)", scene_a, scene_b, K,
                 {"shift": shift, "textured": textured, "seed": seed})


# ----------------------------------------------------------------------------- aperture


@dataclass
class StripeTexture:
    """Albedo = base color x (1 + amplitude sin(2 pi (x . normal) / period)): parallel stripes.

    `normal` (2,) is the unit direction across the stripes in the part's xy plane; the albedo
    is constant along the stripes. Same interface as `textures.BlobTexture.albedo`.
    """

    normal: np.ndarray  # (2,) unit vector
    period: float  # meters
    amplitude: float = 0.6

    def albedo(self, points_local: np.ndarray, base_rgb) -> np.ndarray:
        """(N, 3) albedo in [0, 1] of surface points (N, 3) in the part's frame."""
        phase = 2.0 * np.pi * (points_local[:, :2] @ self.normal) / self.period
        weight = 1.0 + self.amplitude * np.sin(phase)
        return np.clip(np.asarray(base_rgb, dtype=np.float64)[None] * weight[:, None], 0.0, 1.0)


def _floor_scene(num_frames: int, seed: int, num_tracks: int, step_xy: np.ndarray, stripe_normal: np.ndarray,
                 period: float, stripes: bool) -> _Scene:
    """A floor board through all four walls (so no edge is seen), striped or blobbed, moving step_xy per frame."""
    rng = np.random.default_rng([seed, 7003])
    parts = _room_and_table(rng, table=False)
    floor = trimesh.creation.box(extents=(BELT_LENGTH, BELT_LENGTH, BELT_THICKNESS))
    floor.apply_translation((0, 0, BELT_THICKNESS / 2))
    blobs = textures.make_blob_texture(floor, rng, 0.012, density=0.02)  # drawn either way: same tracks
    texture = StripeTexture(stripe_normal, period) if stripes else blobs
    parts.append(RenderPart("floor", 1, floor, assets.PALETTE["yellow"], texture))
    offsets = np.arange(num_frames)[:, None] * np.array([step_xy[0], step_xy[1], 0.0])
    poses = {"room": _translation((0, 0, 0), num_frames), "floor": _translation(offsets, num_frames)}
    local = _table_points(rng, num_tracks)
    local[:, 2] = BELT_THICKNESS
    return _Scene(parts, poses, _static_camera(num_frames), local, np.full(num_tracks, 1))


def aperture_pair(shift: float = 0.05, stripe_angle_deg: float = 30.0, period: float = 0.05, num_frames: int = 4,
                  seed: int = 0, num_tracks: int = 96, stripes: bool = True) -> AmbiguityPair:
    """The aperture problem: a striped floor moving across its stripes (A) or diagonally (B), the same frames.

    B moves `shift` meters per frame along world x; A moves only by the component of that step
    across the stripes (the stripes make angle `stripe_angle_deg` with x). A motion along the
    stripes changes no pixel, so A and B render alike while their tracks differ by the along-stripe
    component, shift * cos(angle) per frame. With `stripes=False` the floor carries blobs (the control).
    """
    if not np.isfinite(shift) or abs(shift) * (num_frames - 1) > (BELT_LENGTH - assets.ROOM_EXTENT[0]) / 2:
        raise ValueError(f"|shift| * (num_frames - 1) must stay below {(BELT_LENGTH - assets.ROOM_EXTENT[0]) / 2} m")
    _check_frames(num_frames)
    angle = np.radians(stripe_angle_deg)
    along = np.array([np.cos(angle), np.sin(angle)])
    normal = np.array([-np.sin(angle), np.cos(angle)])
    step_b = np.array([shift, 0.0])
    step_a = normal * (step_b @ normal)
    K = intrinsics_from_fov(WIDTH, HEIGHT, FOV_Y_DEG)
    scene_a = _floor_scene(num_frames, seed, num_tracks, step_a, normal, period, stripes)
    scene_b = _floor_scene(num_frames, seed, num_tracks, step_b, normal, period, stripes)
    return _pair("aperture", f"stripes at {stripe_angle_deg:g} deg: motion across them (A) vs diagonal (B)",
                 scene_a, scene_b, K, {"shift": shift, "stripe_angle_deg": stripe_angle_deg,
                                       "along_stripes_m_per_frame": float(step_b @ along), "stripes": stripes})
