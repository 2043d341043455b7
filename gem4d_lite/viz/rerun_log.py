"""Write an episode to a rerun recording (.rrd) on a "frame" timeline.

Open the file with `rerun episode.rrd`, or in a notebook with `rr.notebook_show()` when the
notebook viewer is installed. Entity paths (all under `world/` are in world meters, z up):

    world                        ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/camera                 Transform3D world_T_cam per frame (camera -> world)
    world/camera/image           Pinhole K (static; camera_xyz = RDF, the OpenCV convention)
    world/camera/image/rgb       Image (H, W, 3) uint8
    world/camera/image/depth     DepthImage, meters (meter = 1.0)
    world/camera/image/instance  SegmentationImage of instance ids (+ static AnnotationContext)
    world/camera/image/tracks    Points2D of the tracks visible in this frame, one color per track
    world/points                 Points3D of this frame's depth back-projected, colored by RGB
    world/tracks                 Points3D of all P track points (occluded ones drawn smaller)
    world/tracks/trails          LineStrips3D: each track's path from frame 0 to this frame
    world/ee                     Transform3D world_T_ee + TransformAxes3D (a small triad)
    world/ee_trajectory          LineStrips3D: the EE position from frame 0 to this frame
    world/arm/<link>             Transform3D world_T_link per frame + static Mesh3D of the link
    plots/gripper                Scalars: gripper opening, meters
    plots/joints/<joint>         Scalars: arm joint angle, radians (one entity per joint)

Pixel convention: the package puts pixel centers at integer (u, v) (docs/design.md §4 Conventions),
rerun puts them at +0.5 (pixel (0, 0) covers [0, 1] x [0, 1]). Points2D and the pinhole's
principal point are therefore shifted by `RERUN_PIXEL_OFFSET`, so that 2D tracks sit on
their pixels and 3D points project where the images show them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gem4d_lite.viz.plots import frame_point_cloud, track_colors
from gem4d_lite.world.arm import GRIPPER_LINKS, default_arm
from gem4d_lite.world.assets import FIXED_COLORS
from gem4d_lite.world.episode import Episode
from gem4d_lite.world.robot_description import ARM_JOINTS

RERUN_PIXEL_OFFSET = 0.5
CAMERA = "world/camera"
IMAGE = "world/camera/image"
ENTITY_PATHS: dict[str, str] = {
    "world": "world",
    "camera": CAMERA,
    "pinhole": IMAGE,
    "rgb": f"{IMAGE}/rgb",
    "depth": f"{IMAGE}/depth",
    "instance": f"{IMAGE}/instance",
    "tracks_2d": f"{IMAGE}/tracks",
    "points": "world/points",
    "tracks_3d": "world/tracks",
    "trails": "world/tracks/trails",
    "ee": "world/ee",
    "ee_trajectory": "world/ee_trajectory",
    "arm": "world/arm",  # + /<link name>
    "gripper": "plots/gripper",
    "joints": "plots/joints",  # + /<joint name>
}


def rerun_transform(A_T_B: np.ndarray) -> rr.Transform3D:
    """A rerun Transform3D that maps child (B) coordinates to parent (A) coordinates."""
    return rr.Transform3D(translation=A_T_B[:3, 3], mat3x3=A_T_B[:3, :3])


def default_blueprint() -> rrb.Blueprint:
    """3D world on the left; the camera image (with tracks) and the time series on the right."""
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="world", name="world"),
        rrb.Vertical(
            rrb.Spatial2DView(origin=IMAGE, name="camera"),
            rrb.TimeSeriesView(origin="plots", name="gripper and joints"),
        ),
        column_shares=[2, 1],
    ))


def _log_static(rec: rr.RecordingStream, episode: Episode, link_names: list[str]) -> None:
    height, width = episode.depth.shape[1:]
    K = np.asarray(episode.K, dtype=np.float64).copy()
    K[:2, 2] += RERUN_PIXEL_OFFSET
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(IMAGE, rr.Pinhole(image_from_camera=K, resolution=[width, height],
                              camera_xyz=rr.ViewCoordinates.RDF), static=True)
    rec.log(ENTITY_PATHS["instance"], rr.AnnotationContext(list(enumerate(episode.instance_names))), static=True)
    arm = default_arm()
    for name in link_names:
        mesh = arm.link_meshes[name]
        color = FIXED_COLORS["gripper" if name in GRIPPER_LINKS else "arm"]
        rec.log(f"world/arm/{name}", rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces,
                                               vertex_normals=mesh.vertex_normals,
                                               albedo_factor=[*color, 1.0]), static=True)
    for joint in ARM_JOINTS:
        rec.log(f"plots/joints/{joint}", rr.SeriesLines(names=joint), static=True)
    rec.log("plots/gripper", rr.SeriesLines(names="gripper opening (m)"), static=True)


def _log_frame(rec: rr.RecordingStream, episode: Episode, f: int, colors: np.ndarray,
               link_poses: dict[str, np.ndarray]) -> None:
    rec.set_time("frame", sequence=f)
    rec.log(CAMERA, rerun_transform(episode.world_T_cam[f]))
    rec.log(ENTITY_PATHS["rgb"], rr.Image(episode.rgb[f]))
    rec.log(ENTITY_PATHS["depth"], rr.DepthImage(episode.depth[f], meter=1.0))
    rec.log(ENTITY_PATHS["instance"], rr.SegmentationImage(episode.instance[f].astype(np.uint16)))
    visible = episode.visible[f]
    rec.log(ENTITY_PATHS["tracks_2d"], rr.Points2D(episode.tracks[f, visible] + RERUN_PIXEL_OFFSET,
                                                   colors=colors[visible], radii=0.8))
    points, rgb = frame_point_cloud(episode, f)
    rec.log(ENTITY_PATHS["points"], rr.Points3D(points, colors=rgb, radii=0.004))
    rec.log(ENTITY_PATHS["tracks_3d"], rr.Points3D(episode.track_points[f], colors=colors,
                                                   radii=np.where(visible, 0.005, 0.0025)))
    trails = np.swapaxes(episode.track_points[: f + 1], 0, 1)  # (P, f + 1, 3)
    rec.log(ENTITY_PATHS["trails"], rr.LineStrips3D(trails, colors=colors, radii=0.001))
    rec.log(ENTITY_PATHS["ee"], rerun_transform(episode.world_T_ee[f]), rr.TransformAxes3D(axis_length=0.05))
    rec.log(ENTITY_PATHS["ee_trajectory"], rr.LineStrips3D([episode.world_T_ee[: f + 1, :3, 3]],
                                                           colors=[FIXED_COLORS["gripper"]], radii=0.002))
    for name, poses in link_poses.items():
        rec.log(f"world/arm/{name}", rerun_transform(poses[f]))
    rec.log(ENTITY_PATHS["gripper"], rr.Scalars(float(episode.gripper[f])))
    for joint, angle in zip(ARM_JOINTS, episode.joints[f]):
        rec.log(f"plots/joints/{joint}", rr.Scalars(float(angle)))


def log_episode(episode: Episode, path: str | Path, recording_name: str = "gem4d_lite") -> Path:
    """Write `episode` to the .rrd file `path` (see the module docstring for the entity paths).

    `recording_name` is the application id the viewer shows; the recording itself is named
    "<task> seed <seed>". A default blueprint (3D view, camera view, time series) is saved along.
    Uses its own RecordingStream (the global `rr` recording is left alone), so it can be
    called any number of times in one process; the file is complete when this returns.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(recording_name)
    rec.save(path, default_blueprint=default_blueprint())
    try:
        rec.send_recording_name(f"{episode.task} seed {episode.seed}")
        arm = default_arm()
        link_poses = {n: p for n, p in arm.link_poses(episode.joints, episode.gripper).items() if n in arm.link_meshes}
        _log_static(rec, episode, list(link_poses))
        colors = track_colors(episode.tracks.shape[1])
        for f in range(episode.num_frames):
            _log_frame(rec, episode, f, colors, link_poses)
        rec.flush()
    finally:
        rec.disconnect()  # closes the file sink: writes the footer and releases the file
    return path
