"""AIDS made visible: what the three kinds of view share (colors, the clip a view shows, lifted keypoints,
gripper wireframes).

What AIDS extracted from a clip (`aids.pipeline.AIDSResult`) is shown three ways:

- `viz.aids_rerun.log_aids(episode_or_frames, result, path, report)`: a rerun recording (.rrd) on the
  "frame" timeline (the extracted actions and the replayed arm on their own "replay_step" timeline, the
  true frames beside the seen ones when those are not the episode's, see `AIDS_ENTITY_PATHS` and `TRUE_RGB`);
- `viz.aids_meshcat.aids_scene(episode, result)` / `write_aids_html(...)`: a meshcat scene (frame-0 point
  cloud, lifted EE keypoints, the recovered EE trajectory as triads, grasp candidates as small gripper
  wireframes with the chosen one drawn solid, the arm replaying the extracted actions);
- `viz.aids_plots`: matplotlib figures for notebooks: `gate_plot`, `pose_error_plot`, `fault_gallery`,
  `grounding_plot`, `mask_strip`, `grasp_plot`.

What is drawn is what the pipeline used: the thresholds come from `result.config` (the AIDSConfig
the result was extracted with; a `config` argument overrides it, AIDSConfig() when neither is
there), and the grasp candidates are the set the pipeline sampled, `result.grasp_candidates`,
ranked against the pipeline's reference pose, so the chosen grasp is the best-ranked candidate
(`eval.aids_readout`). Running AIDS with chosen thresholds and faults (`extract_with`) is `eval.aids_study`.

Units: meters, radians (plots show millimeters and degrees where said). Colors: accepted
(registration) poses teal, fallback poses orange, everywhere.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from gem4d_lite.aids.grasp import FINGERTIP_BEYOND_EE
from gem4d_lite.geometry.camera import transform_points, unproject
from gem4d_lite.world.episode import Episode
from gem4d_lite.world.robot_description import ArmDimensions

ACCEPTED_COLOR = (0.05, 0.65, 0.65)  # teal: the registration's pose was kept
FALLBACK_COLOR = (1.0, 0.55, 0.0)  # orange: the geometry-kinematics fallback recovered the pose
TRUTH_COLOR = (0.2, 0.2, 0.2)  # the true EE path (dark gray)
CANDIDATE_COLOR = (0.45, 0.55, 0.95)  # grasp candidates (light blue)
CHOSEN_COLOR = (0.75, 0.95, 0.1)  # the chosen grasp (lime)
EVENT_COLORS = {"re-ground": (0.85, 0.1, 0.1), "re-anchor": (0.1, 0.35, 0.9), "lost": (0.3, 0.3, 0.3)}
MAX_CANDIDATES = 30  # grasp candidates drawn (the best-ranked ones)
FINGERS = ArmDimensions()  # the gripper's dimensions (wireframes, boxes)


@dataclass
class ClipView:
    """What AIDS saw: frames (F, H, W, 3) uint8, depth (F, H, W) m or None, K (3, 3) or None,
    source_frame (F,) (the original frame each one shows, -1 for a fake) and the episode, if any."""

    rgb: np.ndarray
    depth: np.ndarray | None
    K: np.ndarray | None
    source_frame: np.ndarray
    episode: Episode | None


def clip_view(episode_or_frames, episode: Episode | None = None) -> ClipView:
    """Normalize the inputs of the viewers: an Episode, a FaultyClip (or anything with .rgb, .depth,
    .source_frame), or a bare (F, H, W, 3) array of frames. `episode` gives K and the truth when the
    first argument is not itself the episode."""
    if isinstance(episode_or_frames, Episode):
        ep = episode_or_frames
        return ClipView(ep.rgb, ep.depth, ep.K, np.arange(ep.num_frames), ep)
    if hasattr(episode_or_frames, "rgb"):
        rgb = np.asarray(episode_or_frames.rgb)
        depth = getattr(episode_or_frames, "depth", None)
        source = getattr(episode_or_frames, "source_frame", None)
    else:
        rgb, depth, source = np.asarray(episode_or_frames), None, None
    if rgb.ndim != 4 or rgb.shape[-1] != 3:
        raise ValueError(f"frames must be (F, H, W, 3), got shape {rgb.shape}")
    source = np.arange(len(rgb)) if source is None else np.asarray(source)
    K = episode.K if episode is not None else None
    return ClipView(rgb, None if depth is None else np.asarray(depth), K, source, episode)


def lift_keypoints(uv: np.ndarray, depth: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray) -> np.ndarray:
    """World points (N, 3) of keypoints uv (N, 2) (pixels, centers at integers), lifted with the depth of
    their nearest pixel; keypoints on non-positive or non-finite depth are left out."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    H, W = depth.shape
    cols = np.clip(np.rint(uv[:, 0]).astype(int), 0, W - 1)
    rows = np.clip(np.rint(uv[:, 1]).astype(int), 0, H - 1)
    z = np.asarray(depth, dtype=np.float64)[rows, cols]
    keep = np.isfinite(z) & (z > 0)
    cam = unproject(uv[keep], z[keep], np.asarray(K, dtype=np.float64))
    return transform_points(np.asarray(world_T_cam, dtype=np.float64), cam).reshape(-1, 3)


def gripper_wireframe(world_T_ee: np.ndarray, width: float) -> np.ndarray:
    """Segment endpoints (8, 3), world meters, of a parallel-jaw gripper drawn at a grasp pose.

    EE frame (world.robot_description): origin at the grasp center, z = approach, y = closing axis.
    Four segments: the two fingers (along z, at y = +-(width/2 + finger_thickness/2), ending at the
    fingertips FINGERTIP_BEYOND_EE past the center), the palm joining their bases, and a wrist stub.
    """
    half = width / 2 + FINGERS.finger_thickness / 2
    tip = FINGERTIP_BEYOND_EE
    base = tip - FINGERS.finger_length
    local = np.array([[0, -half, base], [0, -half, tip], [0, half, base], [0, half, tip],
                      [0, -half, base], [0, half, base], [0, 0, base], [0, 0, base - 0.03]], dtype=np.float64)
    return local @ world_T_ee[:3, :3].T + world_T_ee[:3, 3]


def event_frame(event: str) -> int | None:
    """The frame an AIDS event names ("frame 3: ..." -> 3), None when it names none."""
    match = re.match(r"frame (\d+):", event)
    return int(match.group(1)) if match else None


def rgb255(color) -> list[int]:
    """An RGB color in [0, 1] as 0-255 integers (rerun's colors)."""
    return [round(255 * c) for c in color]
