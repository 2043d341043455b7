"""AIDS in meshcat: `aids_scene` draws what AIDS extracted from an episode (frame-0 point cloud, lifted EE
keypoints, the recovered EE trajectory as triads, grasp candidates as small gripper wireframes with the chosen one
drawn solid, the arm replaying the extracted actions); `write_aids_html` saves it as one page (conventions:
`viz.aids_views`).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as g
    from meshcat.animation import Animation

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.faults import FaultyClip
from gem4d_lite.aids.grasp import FINGERTIP_BEYOND_EE
from gem4d_lite.aids.pipeline import AIDSResult
from gem4d_lite.eval.aids_readout import best_ranked, config_of, grasp_candidates, pose_sources
from gem4d_lite.eval.aids_readout import replay_states as replay_states_of
from gem4d_lite.viz.aids_views import (ACCEPTED_COLOR, CANDIDATE_COLOR, CHOSEN_COLOR, FALLBACK_COLOR, FINGERS,
                                       MAX_CANDIDATES, TRUTH_COLOR, gripper_wireframe, lift_keypoints)
from gem4d_lite.viz.meshcat_scene import POINT_SIZE, hex_color, shared_visualizer
from gem4d_lite.viz.plots import frame_point_cloud, track_colors
from gem4d_lite.world.arm import GRIPPER_LINKS, default_arm
from gem4d_lite.world.assets import BLOCK_SIZE, FIXED_COLORS, PALETTE, block_mesh
from gem4d_lite.world.episode import Episode

ROOT = "aids"  # the scene path AIDS draws under (an episode's scene: meshcat_scene.ROOT, "episode")
POSE_TRIAD_SCALE = 0.035  # meters: the recovered EE poses' triads (a little shorter than the episode's TRIAD_SCALE)
KEYPOINT_SIZE = 0.006  # meters


def triad_segments(color, scale: float = POSE_TRIAD_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """A one-hue triad: segment endpoints (6, 3) in the EE's own frame and vertex colors (6, 3) in [0, 1].

    x, y, z axes are `scale` long and drawn in 55%, 75% and 100% of `color` (z, the approach axis,
    brightest); the scene places it with the pose's transform.
    """
    ends = np.array([[0, 0, 0], [scale, 0, 0], [0, 0, 0], [0, scale, 0], [0, 0, 0], [0, 0, scale]], dtype=np.float64)
    shades = np.repeat(np.array([0.55, 0.75, 1.0]), 2)[:, None] * np.asarray(color, dtype=np.float64)[None]
    return ends, shades


def _segments_object(points: np.ndarray, colors: np.ndarray | None = None, color=None) -> g.LineSegments:
    geometry = g.PointsGeometry(points.T.astype(np.float32),
                                None if colors is None else colors.T.astype(np.float32))
    material = g.LineBasicMaterial(vertexColors=True) if colors is not None else g.LineBasicMaterial(color=hex_color(color))
    return g.LineSegments(geometry, material)


def _chosen_boxes(pose: np.ndarray, width: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """part -> (box extents (3,), world_T_box (4, 4)) of the chosen grasp drawn solid."""
    half = width / 2 + FINGERS.finger_thickness / 2
    tip = FINGERTIP_BEYOND_EE
    base = tip - FINGERS.finger_length
    parts = {
        "left_finger": ([FINGERS.finger_width, FINGERS.finger_thickness, FINGERS.finger_length],
                        [0.0, -half, (base + tip) / 2]),
        "right_finger": ([FINGERS.finger_width, FINGERS.finger_thickness, FINGERS.finger_length],
                         [0.0, half, (base + tip) / 2]),
        "palm": ([FINGERS.finger_width, 2 * half + FINGERS.finger_thickness, FINGERS.palm_thickness],
                 [0.0, 0.0, base - FINGERS.palm_thickness / 2]),
    }
    out = {}
    for name, (extents, center) in parts.items():
        local = np.eye(4)
        local[:3, 3] = center
        out[name] = (np.asarray(extents), pose @ local)
    return out


def _set_camera(vis: meshcat.Visualizer, center: np.ndarray, world_T_cam0: np.ndarray, scale: float = 1.0) -> None:
    """Orbit around `center`, starting behind the first camera (meshcat's camera frame is y-up)."""
    pose = np.eye(4)
    pose[:3, 3] = center
    vis["/Cameras/default"].set_transform(pose)
    x, y, z = (world_T_cam0[:3, 3] - center) * scale
    vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x), float(z), float(-y)])


def aids_scene(episode: Episode, result: AIDSResult, replay_states: list | None = None,
               vis: meshcat.Visualizer | None = None, clip: FaultyClip | None = None,
               config: AIDSConfig | None = None, fps: float = 4.0, play: bool = True) -> meshcat.Visualizer:
    """Draw what AIDS extracted from `episode` into `vis` (default: the shared visualizer), under `aids/`.

    Scene paths (under `/meshcat`; NNN = zero-padded frame index, KK = candidate rank):

        aids/cloud                      PointCloud: frame 0 back-projected (walls left out)
        aids/ee_keypoints/frame_NNN     PointCloud: frame NNN's reliable EE keypoints lifted with depth
        aids/trajectory/frame_NNN       one-hue triad at the recovered EE pose: teal = registration, orange = fallback
        aids/trajectory/path            Line through the recovered EE positions
        aids/truth/path                 Line through the true EE positions
        aids/grasps/candidate_KK        gripper wireframe of the KK-th best-ranked candidate (at most 30)
        aids/grasps/chosen/<part>       the chosen grasp as solid boxes (fingers + palm)
        aids/arm/<link>/mesh            the arm replaying the extracted actions (animated)
        aids/objects/<block>/mesh       the blocks as the replay moves them (animated)

    `clip`: the corrupted clip AIDS saw (`faulty_clip`), whose depth lifts the keypoints (default:
    the episode's). `replay_states`: SimStates of a replay; by default the actions are replayed here
    (nothing is animated when AIDS failed before producing actions). The candidates are the pipeline's
    (`result.grasp_candidates`), ranked with `config` (default: `result.config`).
    """
    vis = vis if vis is not None else shared_visualizer()
    config = config_of(result, config)
    vis[ROOT].delete()
    points, colors = frame_point_cloud(episode, 0)
    vis[f"{ROOT}/cloud"].set_object(g.PointCloud(points.T.astype(np.float32), (colors.T / 255.0).astype(np.float32),
                                                 size=POINT_SIZE))
    depth = clip.depth if clip is not None else episode.depth
    if result.gate is not None and result.world_T_cam is not None:
        frame_colors = track_colors(len(result.gate.keypoints)) / 255.0
        for t, uv in enumerate(result.gate.keypoints):
            lifted = lift_keypoints(uv, depth[t], episode.K, result.world_T_cam[t])
            if len(lifted):
                shade = np.repeat(frame_colors[t][None], len(lifted), 0)
                vis[f"{ROOT}/ee_keypoints/frame_{t:03d}"].set_object(
                    g.PointCloud(lifted.T.astype(np.float32), shade.T.astype(np.float32), size=KEYPOINT_SIZE))
    if result.trajectory is not None:
        for t, (pose, source) in enumerate(zip(result.trajectory, pose_sources(result))):
            color = ACCEPTED_COLOR if source == "registration" else FALLBACK_COLOR
            ends, shades = triad_segments(color)
            node = vis[f"{ROOT}/trajectory/frame_{t:03d}"]
            node.set_object(_segments_object(ends, shades))
            node.set_transform(pose)
        vis[f"{ROOT}/trajectory/path"].set_object(g.Line(g.PointsGeometry(result.trajectory[:, :3, 3].T.astype(np.float32)),
                                                         g.LineBasicMaterial(color=hex_color(ACCEPTED_COLOR))))
    vis[f"{ROOT}/truth/path"].set_object(g.Line(g.PointsGeometry(episode.world_T_ee[:, :3, 3].T.astype(np.float32)),
                                                g.LineBasicMaterial(color=hex_color(TRUTH_COLOR))))
    if result.grasp is not None:
        candidates = grasp_candidates(result)
        for rank, i in enumerate(best_ranked(candidates, result, config, MAX_CANDIDATES)):
            wire = gripper_wireframe(candidates.poses[i], candidates.widths[i])
            vis[f"{ROOT}/grasps/candidate_{rank:02d}"].set_object(_segments_object(wire, color=CANDIDATE_COLOR))
        for part, (extents, pose) in _chosen_boxes(result.grasp.pose, result.grasp.width).items():
            node = vis[f"{ROOT}/grasps/chosen/{part}"]
            node.set_object(g.Box(extents.tolist()), g.MeshLambertMaterial(color=hex_color(CHOSEN_COLOR)))
            node.set_transform(pose)
    if replay_states is None:
        replay_states = replay_states_of(episode, result)
    anim = Animation(default_framerate=fps)
    if replay_states:
        _add_replay(vis, replay_states, anim)
        vis.set_animation(anim, play=play, repetitions=1)
    center = points.mean(0) if len(points) else np.zeros(3)
    _set_camera(vis, center, episode.world_T_cam[0])
    return vis


def _add_replay(vis: meshcat.Visualizer, states: list, anim: Animation) -> None:
    arm = default_arm()
    joints = np.stack([s.joints for s in states])
    gripper = np.array([s.gripper for s in states])
    poses = arm.link_poses(joints, gripper)
    for name, mesh in arm.link_meshes.items():
        color = FIXED_COLORS["gripper" if name in GRIPPER_LINKS else "arm"]
        group = f"{ROOT}/arm/{name}"  # animated group, geometry one level below (see meshcat_scene)
        vis[group]["mesh"].set_object(g.TriangularMeshGeometry(mesh.vertices, mesh.faces),
                                      g.MeshLambertMaterial(color=hex_color(color)))
        vis[group].set_transform(poses[name][0])
        for k in range(len(states)):
            with anim.at_frame(vis, k) as frame:
                frame[group].set_transform(poses[name][k])
    block = block_mesh(BLOCK_SIZE)
    for name in states[0].object_poses:
        if not name.endswith("_block"):
            continue
        color = PALETTE.get(name.split("_")[0], FIXED_COLORS["arm"])
        group = f"{ROOT}/objects/{name}"
        vis[group]["mesh"].set_object(g.TriangularMeshGeometry(block.vertices, block.faces),
                                      g.MeshLambertMaterial(color=hex_color(color), opacity=0.6, transparent=True))
        vis[group].set_transform(states[0].object_poses[name])
        for k, state in enumerate(states):
            with anim.at_frame(vis, k) as frame:
                frame[group].set_transform(state.object_poses[name])


def write_aids_html(episode: Episode, result: AIDSResult, path: str | Path, replay_states: list | None = None,
                    vis: meshcat.Visualizer | None = None, clip: FaultyClip | None = None,
                    config: AIDSConfig | None = None, play: bool = True) -> Path:
    """Build `aids_scene` and save the visualizer as one self-contained HTML page; returns the path.

    The page holds everything in `vis` (with the shared visualizer: also any episode scene drawn there).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene = aids_scene(episode, result, replay_states, vis, clip=clip, config=config, play=play)
    path.write_text(scene.static_html(), encoding="utf-8")
    return path
