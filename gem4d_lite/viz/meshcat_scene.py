"""An episode as an animated meshcat scene, and as a standalone HTML page.

Scene paths (under meshcat's root `/meshcat`; `NNN` is the zero-padded frame index):

    episode/points/frame_NNN/cloud     PointCloud: frame NNN's depth back-projected, colored by RGB
    episode/tracks/segments            LineSegments: each track's step f -> f+1 wherever the point
                                       is visible in both frames, one color per track
    episode/ee/frame_NNN               triad: the EE pose at frame NNN (x red, y green, z blue)
    episode/ee/trajectory              Line through the EE positions
    episode/arm/<link>/mesh            the arm's link meshes (gray; the gripper links magenta)

Animation: one meshcat Animation drives the frame groups. `episode/points/frame_NNN` is
visible only at frame NNN (a boolean `visible` track) and `episode/arm/<link>` follows
world_T_link. Animated properties sit on geometry-free groups with the geometry one level
below, because a static page replays the animation command before the objects it targets
(meshcat keeps it on the root node). Before the animation plays, the page shows frame 0.

Point clouds leave out the room's walls (`plots.DEFAULT_SKIP_INSTANCES`). `scene_commands(html)`
decodes what a saved page contains (the tests use it; so can a curious learner).
"""

from __future__ import annotations

import base64
import re
import warnings
from pathlib import Path

import numpy as np
import umsgpack

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as g
    from meshcat.animation import Animation

from gem4d_lite.viz.plots import frame_point_cloud, track_colors
from gem4d_lite.world.arm import GRIPPER_LINKS, default_arm
from gem4d_lite.world.assets import FIXED_COLORS
from gem4d_lite.world.episode import Episode

ROOT = "episode"
POINT_SIZE = 0.008  # meters (about one 64 x 64 pixel at 0.6 m)
TRIAD_SCALE = 0.04  # meters
_shared: meshcat.Visualizer | None = None


def shared_visualizer() -> meshcat.Visualizer:
    """One meshcat server per process, created on first use (notebooks re-run cells; servers pile up)."""
    global _shared
    if _shared is None:
        _shared = meshcat.Visualizer()
    return _shared


def frame_group(kind: str, frame: int) -> str:
    """Scene path of one frame's group, e.g. frame_group("points", 3) == "episode/points/frame_003"."""
    return f"{ROOT}/{kind}/frame_{frame:03d}"


def hex_color(rgb: tuple[float, float, float]) -> int:
    """A color in [0, 1] as meshcat's 0xRRGGBB integer."""
    r, gr, b = (int(round(255 * c)) for c in rgb)
    return (r << 16) | (gr << 8) | b


def track_segments(episode: Episode) -> tuple[np.ndarray, np.ndarray]:
    """Segment endpoints (2S, 3) in meters and their colors (2S, 3) uint8: every track step f -> f+1
    with the point visible in both frames, in track order."""
    both = episode.visible[:-1] & episode.visible[1:]  # (F-1, P)
    step, track = np.nonzero(both)
    starts = episode.track_points[step, track]
    ends = episode.track_points[step + 1, track]
    colors = track_colors(episode.tracks.shape[1])[track]
    return np.stack([starts, ends], 1).reshape(-1, 3), np.repeat(colors, 2, axis=0)


def _add_point_clouds(vis: meshcat.Visualizer, episode: Episode, anim: Animation) -> None:
    for f in range(episode.num_frames):
        points, rgb = frame_point_cloud(episode, f)
        group = frame_group("points", f)
        vis[group]["cloud"].set_object(g.PointCloud(points.T.astype(np.float32), (rgb.T / 255.0).astype(np.float32),
                                                    size=POINT_SIZE))
        vis[group].set_property("visible", f == 0)
        for k in range(episode.num_frames):
            with anim.at_frame(vis, k) as frame:
                frame[group].set_property("visible", "boolean", k == f)


def _add_tracks(vis: meshcat.Visualizer, episode: Episode) -> None:
    ends, rgb = track_segments(episode)
    if len(ends):
        vis[f"{ROOT}/tracks/segments"].set_object(g.LineSegments(
            g.PointsGeometry(ends.T.astype(np.float32), (rgb.T / 255.0).astype(np.float32)),
            g.LineBasicMaterial(vertexColors=True)))


def _add_ee(vis: meshcat.Visualizer, episode: Episode) -> None:
    for f in range(episode.num_frames):
        vis[frame_group("ee", f)].set_object(g.triad(TRIAD_SCALE))
        vis[frame_group("ee", f)].set_transform(episode.world_T_ee[f])
    path = episode.world_T_ee[:, :3, 3].T.astype(np.float32)
    vis[f"{ROOT}/ee/trajectory"].set_object(g.Line(g.PointsGeometry(path),
                                                   g.LineBasicMaterial(color=hex_color(FIXED_COLORS["gripper"]))))


def _add_arm(vis: meshcat.Visualizer, episode: Episode, anim: Animation) -> None:
    arm = default_arm()
    poses = arm.link_poses(episode.joints, episode.gripper)
    for name, mesh in arm.link_meshes.items():
        color = FIXED_COLORS["gripper" if name in GRIPPER_LINKS else "arm"]
        group = f"{ROOT}/arm/{name}"
        vis[group]["mesh"].set_object(g.TriangularMeshGeometry(mesh.vertices, mesh.faces),
                                      g.MeshLambertMaterial(color=hex_color(color)))
        vis[group].set_transform(poses[name][0])
        for k in range(episode.num_frames):
            with anim.at_frame(vis, k) as frame:
                frame[group].set_transform(poses[name][k])


def _set_camera(vis: meshcat.Visualizer, episode: Episode, distance_scale: float = 1.5) -> None:
    """Orbit around the track points' centroid, starting behind the episode's first camera.

    `/Cameras/default` is the orbit center; the camera's own position is relative to it and
    given in meshcat's y-up camera frame, hence (x, y, z) -> (x, z, -y).
    """
    center = episode.track_points[0].mean(0)
    vis["/Cameras/default"].set_transform(_translation(center))
    x, y, z = (episode.world_T_cam[0, :3, 3] - center) * distance_scale
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])


def _translation(t: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = t
    return pose


def episode_scene(episode: Episode, vis: meshcat.Visualizer | None = None, fps: float = 4.0,
                  play: bool = True, repetitions: int = 1) -> meshcat.Visualizer:
    """Draw `episode` into `vis` (default: the shared visualizer), replacing a previous episode.

    Frames play at `fps`; see the module docstring for what is drawn where.
    """
    vis = vis if vis is not None else shared_visualizer()
    vis[ROOT].delete()
    anim = Animation(default_framerate=fps)
    _add_point_clouds(vis, episode, anim)
    _add_tracks(vis, episode)
    _add_ee(vis, episode)
    _add_arm(vis, episode, anim)
    _set_camera(vis, episode)
    vis.set_animation(anim, play=play, repetitions=repetitions)
    return vis


def write_scene_html(episode: Episode, path: str | Path, vis: meshcat.Visualizer | None = None,
                     play: bool = True) -> Path:
    """Build the scene and write it as one self-contained HTML file (viewer JS included); returns the path.

    With `play` the page plays the episode once on load and stays on the last frame; otherwise it
    shows frame 0 until the animation is started from the viewer's controls.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(episode_scene(episode, vis, play=play).static_html(), encoding="utf-8")
    return path


_COMMAND = re.compile(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)')


def scene_commands(html: str) -> list[dict]:
    """Decode the drawing commands embedded in a static meshcat page (msgpack dicts, in page order).

    Each has a "type" (set_object, set_transform, set_property, set_animation) and a "path";
    handy to check what a page contains without a browser.
    """
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in _COMMAND.findall(html)]


def command_objects(commands: list[dict]) -> dict[str, dict]:
    """path -> lowered object of every set_object command."""
    return {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}


def command_transforms(commands: list[dict]) -> dict[str, np.ndarray]:
    """path -> 4x4 matrix of every set_transform command (meshcat sends them column-major)."""
    return {c["path"]: np.reshape(c["matrix"], (4, 4)).T for c in commands if c["type"] == "set_transform"}


def geometry_attribute(obj: dict, name: str) -> np.ndarray:
    """A geometry attribute (position, color) of a lowered meshcat object as an (N, itemSize) array."""
    data = obj["geometries"][0]["data"]["attributes"][name]
    values = np.frombuffer(data["array"].data, dtype=np.float32)
    return values.reshape(-1, data["itemSize"])
