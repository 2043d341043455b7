"""AIDS made visible: a rerun recording, a meshcat scene, matplotlib figures and the notebook's pure functions.

What AIDS extracted from a clip (`aids.pipeline.AIDSResult`) is shown three ways:

- `log_aids(episode_or_frames, result, path, report)`: a rerun recording (.rrd) on the "frame"
  timeline (the extracted actions and the replayed arm on their own "replay_step" timeline, the true
  frames beside the seen ones when those are not the episode's, see `AIDS_ENTITY_PATHS` and `TRUE_RGB`);
- `aids_scene(episode, result)` / `write_aids_html(...)`: a meshcat scene (frame-0 point cloud,
  lifted EE keypoints, the recovered EE trajectory as triads, grasp candidates as small gripper
  wireframes with the chosen one drawn solid, the arm replaying the extracted actions);
- matplotlib figures for notebooks: `gate_plot`, `pose_error_plot`, `fault_gallery`,
  `grounding_plot`, `mask_strip`, `grasp_plot`.

`extract_with(episode, tau, delta, kappa_star, eps_t, eps_R, fault, strength, ..., kappa_floor=)` runs
AIDS on an episode with those thresholds and one injected fault and returns plain numbers; the
notebook's widget calls it and so do the tests.

What is drawn is what the pipeline used: the thresholds come from `result.config` (the AIDSConfig
the result was extracted with; a `config` argument overrides it, AIDSConfig() when neither is
there), and the grasp candidates are the set the pipeline sampled, `result.grasp_candidates`,
ranked against the pipeline's reference pose, so the chosen grasp is the best-ranked candidate.

Units: meters, radians (plots show millimeters and degrees where said). Colors: accepted
(registration) poses teal, fallback poses orange, everywhere.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from matplotlib.figure import Figure

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as g
    from meshcat.animation import Animation

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.evaluate import VARIANTS, EpisodeReport, run_on_episode
from gem4d_lite.aids.faults import FaultyClip, inject_fault
from gem4d_lite.aids.grasp import FINGERTIP_BEYOND_EE, GraspCandidates, rank_grasps
from gem4d_lite.aids.pipeline import AIDSResult, replay_actions
from gem4d_lite.geometry.camera import transform_points, unproject
from gem4d_lite.viz.meshcat_scene import hex_color, shared_visualizer
from gem4d_lite.viz.plots import frame_point_cloud, track_colors
from gem4d_lite.viz.rerun_log import RERUN_PIXEL_OFFSET, rerun_transform
from gem4d_lite.world.arm import GRIPPER_LINKS, default_arm
from gem4d_lite.world.assets import BLOCK_SIZE, FIXED_COLORS, PALETTE, block_mesh
from gem4d_lite.world.episode import Episode
from gem4d_lite.world.robot_description import ARM_JOINTS, ArmDimensions
from gem4d_lite.world.tasks import TaskSpec

ACCEPTED_COLOR = (0.05, 0.65, 0.65)  # teal: the registration's pose was kept
FALLBACK_COLOR = (1.0, 0.55, 0.0)  # orange: the geometry-kinematics fallback recovered the pose
TRUTH_COLOR = (0.2, 0.2, 0.2)  # the true EE path (dark gray)
CANDIDATE_COLOR = (0.45, 0.55, 0.95)  # grasp candidates (light blue)
CHOSEN_COLOR = (0.75, 0.95, 0.1)  # the chosen grasp (lime)
EVENT_COLORS = {"re-ground": (0.85, 0.1, 0.1), "re-anchor": (0.1, 0.35, 0.9), "lost": (0.3, 0.3, 0.3)}
MAX_CANDIDATES = 30  # grasp candidates drawn (the best-ranked ones)
_FINGERS = ArmDimensions()

# ----------------------------------------------------------------------------- shared helpers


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


def faulty_clip(episode: Episode, fault: str = "none", strength: float = 1.0, fault_seed: int = 0) -> FaultyClip:
    """The corrupted clip exactly as `aids.evaluate.run_on_episode` builds it (occluder on the true EE mask)."""
    ee_masks = episode.instance == episode.instance_names.index("gripper")
    return inject_fault(episode.rgb, episode.depth, fault, strength, np.random.default_rng(fault_seed), ee_masks)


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
    half = width / 2 + _FINGERS.finger_thickness / 2
    tip = FINGERTIP_BEYOND_EE
    base = tip - _FINGERS.finger_length
    local = np.array([[0, -half, base], [0, -half, tip], [0, half, base], [0, half, tip],
                      [0, -half, base], [0, half, base], [0, 0, base], [0, 0, base - 0.03]], dtype=np.float64)
    return local @ world_T_ee[:3, :3].T + world_T_ee[:3, 3]


def config_of(result: AIDSResult, config: AIDSConfig | None = None) -> AIDSConfig:
    """The thresholds to draw: `config` if given, else the config the result was extracted with
    (`result.config`), else AIDSConfig()."""
    if config is not None:
        return config
    own = getattr(result, "config", None)
    return own if own is not None else AIDSConfig()


def grasp_candidates(result: AIDSResult) -> GraspCandidates:
    """The grasp candidates the pipeline sampled (`result.grasp_candidates`); an empty set, with the
    reason as its message, when it sampled none (a reach or slide task, or AIDS failed before the grasp)."""
    if result.grasp_candidates is not None:
        return result.grasp_candidates
    why = (f"AIDS {result.status} at {result.stage}: {result.reason}" if not result.ok
           else f"task {result.task or '?'} samples no grasp")
    return GraspCandidates.empty(f"no grasp candidates ({why})")


def best_ranked(candidates: GraspCandidates, result: AIDSResult, config: AIDSConfig | None = None,
                limit: int = MAX_CANDIDATES) -> np.ndarray:
    """Indices of at most `limit` candidates, best first, ranked against the reference EE pose the
    pipeline used (the recovered pose at `result.grasp_frame`, with `config_of(result, config).grasp`);
    in sampler order without one. For the pipeline's own candidates the first is `result.grasp.index`."""
    config = config_of(result, config)
    if candidates.is_empty:
        return np.zeros(0, dtype=int)
    if result.trajectory is not None and result.grasp_frame is not None:
        order, _ = rank_grasps(candidates, result.trajectory[result.grasp_frame], config.grasp)
    else:
        order = np.arange(len(candidates))
    return order[:limit]


def _pose_thresholds(result: AIDSResult, kappa_star, fallback, kappa_floor) -> tuple[float, bool, float]:
    pose = config_of(result).pose
    return (pose.kappa_star if kappa_star is None else kappa_star, pose.fallback if fallback is None else fallback,
            pose.kappa_floor if kappa_floor is None else kappa_floor)


def temporal_check_frames(result: AIDSResult, kappa_star: float | None = None, fallback: bool | None = None,
                          kappa_floor: float | None = None) -> list[int]:
    """Frames whose registration went through the temporal (jump) check of `aids.fallback`: registered,
    t >= 1 and kappa_floor <= kappa < kappa*. Thresholds left None are the result's (`result.config`).

    (Frame 0 has no previous pose; an unregistered frame is rejected outright, a fit below the floor
    too, before any jump is measured; with the fallback off nothing is checked.)
    """
    kappa_star, fallback, kappa_floor = _pose_thresholds(result, kappa_star, fallback, kappa_floor)
    if not fallback:
        return []
    return [t for t, e in enumerate(result.estimates)
            if t >= 1 and e is not None and e.ok and kappa_floor <= e.kappa < kappa_star]


def floor_rejected_frames(result: AIDSResult, fallback: bool | None = None,
                          kappa_floor: float | None = None) -> list[int]:
    """Frames whose registration the kappa floor rejected, whatever the jump: registered, t >= 1 and
    kappa < kappa_floor (thresholds left None are the result's; none with the fallback off)."""
    _, fallback, kappa_floor = _pose_thresholds(result, None, fallback, kappa_floor)
    if not fallback:
        return []
    return [t for t, e in enumerate(result.estimates) if t >= 1 and e is not None and e.ok and e.kappa < kappa_floor]


def _frame_of(event: str) -> int | None:
    match = re.match(r"frame (\d+):", event)
    return int(match.group(1)) if match else None


def _rgb255(color) -> list[int]:
    return [round(255 * c) for c in color]


def _sources(result: AIDSResult) -> list[str]:
    if result.recovered is None:
        return []
    return list(result.recovered.source)


def _replay_states(episode: Episode, result: AIDSResult):
    if result.actions_joints is None:
        return None
    spec = TaskSpec(episode.task, episode.instruction, episode.task_objects)
    _, states = replay_actions(result, episode.layout(), spec, episode.joints[0], episode.gripper[0],
                               substeps=episode.config["substeps"])
    return states


# ----------------------------------------------------------------------------- rerun

IMAGE = "world/camera/image"
AIDS_ENTITY_PATHS: dict[str, str] = {
    "world": "world",
    "camera": "world/camera",  # Transform3D: the camera pose AIDS used (estimated or given)
    "pinhole": IMAGE,  # Pinhole K (static), when K is known
    "rgb": f"{IMAGE}/rgb",  # the frames AIDS saw (corrupted ones included)
    "ee_mask": f"{IMAGE}/ee_mask",  # SegmentationImage: 1 = the gate's EE mask of this frame
    "keypoints_2d": f"{IMAGE}/ee_keypoints",  # Points2D: reliable EE keypoints of this frame
    "keypoints_3d": "world/ee_keypoints",  # Points3D: the same keypoints lifted with depth
    "cloud": "world/points",  # Points3D: frame 0 back-projected (episode given)
    "trajectory": "world/aids/trajectory",  # LineStrips3D (static): the recovered EE path
    "poses": "world/aids/poses",  # Points3D (static): one per frame, teal accepted / orange fallback
    "ee": "world/aids/ee",  # Transform3D + axes: the recovered EE pose of this frame
    "truth_trajectory": "world/truth/trajectory",  # LineStrips3D (static), episode given
    "truth_ee": "world/truth/ee",  # Transform3D + axes: the true EE pose of this frame's source frame
    "candidates": "world/grasp/candidates",  # LineStrips3D (static): up to 30 candidate wireframes
    "chosen": "world/grasp/chosen",  # LineStrips3D (static): the chosen grasp
    "arm": "world/replay/arm",  # + /<link>: Mesh3D (static) + Transform3D on the "replay_step" timeline
    "retention": "plots/gate/retention",  # Scalars s_t, as measured (before the gate acts on it)
    "drop": "plots/gate/drop",  # Scalars ds_t (against the anchors in use after frame t-1's intervention)
    "tau": "plots/gate/tau",  # Scalars, constant tau
    "minus_delta": "plots/gate/minus_delta",  # Scalars, constant -delta
    "marker": "plots/gate/events",  # + /<kind>: Scalars s_t at the event frames
    "kappa": "plots/pose/kappa",  # Scalars kappa_t (0 where nothing was registered)
    "kappa_star": "plots/pose/kappa_star",  # Scalars, constant kappa*
    "kappa_floor": "plots/pose/kappa_floor",  # Scalars, constant kappa floor (fits below it are rejected)
    "translation_error": "plots/error/translation_mm",  # Scalars, report given (frames with a truth)
    "rotation_error": "plots/error/rotation_deg",  # Scalars, report given
    "events": "events",  # TextLog: every AIDS event, at its frame
    "actions_joints": "plots/actions/joints",  # Scalars (6 series): joint targets, "replay_step" k + 1 = action k
    "actions_gripper": "plots/actions/gripper",  # Scalars: gripper opening commands (m), same steps
}
TRUE_RGB = "truth/rgb"  # Image: the true frame each seen frame shows (when the frames seen are not the episode's)


def aids_blueprint(truth: bool = False) -> rrb.Blueprint:
    """3D world and camera (and, with `truth`, the true frames) on top; gate signals, kappa, pose errors,
    actions and the event log below."""
    top = [rrb.Spatial3DView(origin="world", name="world"),
           rrb.Spatial2DView(origin=IMAGE, name="camera + EE keypoints")]
    if truth:
        top.append(rrb.Spatial2DView(origin="truth", name="true frames"))
    return rrb.Blueprint(rrb.Vertical(
        rrb.Horizontal(*top, column_shares=[2] + [1] * (len(top) - 1)),
        rrb.Horizontal(rrb.TimeSeriesView(origin="plots/gate", name="gate: s_t, ds_t"),
                       rrb.TimeSeriesView(origin="plots/pose", name="kappa"),
                       rrb.TimeSeriesView(origin="plots/error", name="pose error"),
                       rrb.TimeSeriesView(origin="plots/actions", name="actions (replay_step)"),
                       rrb.TextLogView(origin="events", name="events")),
        row_shares=[3, 2],
    ))


def _log_series_styles(rec: rr.RecordingStream) -> None:
    P = AIDS_ENTITY_PATHS
    styles = [("retention", "s_t retention", (0.1, 0.4, 0.8)), ("drop", "ds_t drop", (0.8, 0.3, 0.1)),
              ("tau", "tau", (0.1, 0.4, 0.8)), ("minus_delta", "-delta", (0.8, 0.3, 0.1)),
              ("kappa", "kappa", (0.3, 0.3, 0.3)), ("kappa_star", "kappa*", (0.6, 0.6, 0.6)),
              ("kappa_floor", "kappa floor", (0.8, 0.2, 0.2)),
              ("translation_error", "translation error (mm)", ACCEPTED_COLOR),
              ("rotation_error", "rotation error (deg)", FALLBACK_COLOR)]
    for key, name, color in styles:
        width = 1.0 if key in ("tau", "minus_delta", "kappa_star", "kappa_floor") else 2.0
        rec.log(P[key], rr.SeriesLines(names=name, colors=[_rgb255(color)], widths=width), static=True)
    for kind, color in EVENT_COLORS.items():
        rec.log(f"{P['marker']}/{kind}", rr.SeriesPoints(names=kind, colors=[_rgb255(color)], markers="cross",
                                                         marker_sizes=6.0), static=True)
    rec.log(P["actions_joints"], rr.SeriesLines(names=[f"{j} target (rad)" for j in ARM_JOINTS]), static=True)
    rec.log(P["actions_gripper"], rr.SeriesLines(names="gripper command (m)"), static=True)


def log_aids(episode_or_frames, result: AIDSResult, path: str | Path, report: EpisodeReport | None = None,
             config: AIDSConfig | None = None, episode: Episode | None = None, replay_states: list | None = None,
             replay: bool = True, recording_name: str = "gem4d_lite_aids") -> Path:
    """Write what AIDS extracted to the .rrd file `path` (entity paths in `AIDS_ENTITY_PATHS`).

    episode_or_frames: the Episode AIDS ran on (clean frames), or the frames it saw (a FaultyClip
    from `faulty_clip`, a rollout, or a bare (F, H, W, 3) array) with `episode` for K and the truth;
    then the true frames go along under `TRUE_RGB`. The extracted actions (joint targets and gripper
    commands) are logged as series on the "replay_step" timeline.
    `config` overrides the thresholds drawn as constant series (default: `result.config`). `report` adds the
    per-frame pose errors. The arm replaying the actions goes on the "replay_step" timeline: the
    given `replay_states` (SimStates), else, with `replay` and an episode, a fresh replay.
    A failed result is logged as far as it got. Returns the path; the file is complete on return.
    """
    config = config_of(result, config)
    clip = clip_view(episode_or_frames, episode)
    ep = clip.episode
    P = AIDS_ENTITY_PATHS
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    truth = ep is not None and not isinstance(episode_or_frames, Episode)
    rec = rr.RecordingStream(recording_name)
    rec.save(path, default_blueprint=aids_blueprint(truth))
    try:
        title = result.task or (ep.task if ep is not None else "clip")
        rec.send_recording_name(f"AIDS {title} ({result.status})" + (f" seed {ep.seed}" if ep is not None else ""))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        F, H, W = clip.rgb.shape[:3]
        if clip.K is not None:
            K = np.asarray(clip.K, dtype=np.float64).copy()
            K[:2, 2] += RERUN_PIXEL_OFFSET
            rec.log(P["pinhole"], rr.Pinhole(image_from_camera=K, resolution=[W, H],
                                             camera_xyz=rr.ViewCoordinates.RDF), static=True)
        rec.log(P["ee_mask"], rr.AnnotationContext([(0, "background", (0, 0, 0, 0)),
                                                    (1, "EE mask", (*_rgb255(FIXED_COLORS["gripper"]), 140))]),
                static=True)
        _log_series_styles(rec)
        if ep is not None:
            points, colors = frame_point_cloud(ep, 0)
            rec.log(P["cloud"], rr.Points3D(points, colors=colors, radii=0.003), static=True)
            rec.log(P["truth_trajectory"], rr.LineStrips3D([ep.world_T_ee[:, :3, 3]], colors=[_rgb255(TRUTH_COLOR)],
                                                           radii=0.0015), static=True)
        _log_static_trajectory(rec, result)
        _log_static_grasps(rec, result, config)
        gate = result.gate
        kappa = result.kappa if result.estimates else None
        events_by_frame: dict[int, list[str]] = {}
        for text in result.events:
            frame = _frame_of(text)
            events_by_frame.setdefault(frame if frame is not None else F - 1, []).append(text)
        for f in range(F):
            rec.set_time("frame", sequence=f)
            rec.log(P["rgb"], rr.Image(clip.rgb[f]))
            if result.world_T_cam is not None:
                rec.log(P["camera"], rerun_transform(result.world_T_cam[f]))
            if gate is not None:
                rec.log(P["ee_mask"], rr.SegmentationImage(gate.masks[f].astype(np.uint8)))
                uv = np.asarray(gate.keypoints[f], dtype=np.float64).reshape(-1, 2)
                rec.log(P["keypoints_2d"], rr.Points2D(uv + RERUN_PIXEL_OFFSET, colors=[_rgb255(CHOSEN_COLOR)],
                                                       radii=0.6))
                if clip.depth is not None and clip.K is not None and result.world_T_cam is not None:
                    lifted = lift_keypoints(uv, clip.depth[f], clip.K, result.world_T_cam[f])
                    rec.log(P["keypoints_3d"], rr.Points3D(lifted, colors=[_rgb255(CHOSEN_COLOR)], radii=0.003))
                rec.log(P["retention"], rr.Scalars(float(gate.retention[f])))
                rec.log(P["drop"], rr.Scalars(float(gate.drop[f])))
                rec.log(P["tau"], rr.Scalars(float(config.gate.tau)))
                rec.log(P["minus_delta"], rr.Scalars(float(-config.gate.delta)))
                for event in gate.events:
                    if event.frame == f:
                        rec.log(f"{P['marker']}/{event.kind}", rr.Scalars(float(event.retention)))
            if kappa is not None and f < len(kappa):
                rec.log(P["kappa"], rr.Scalars(float(kappa[f])))
                rec.log(P["kappa_star"], rr.Scalars(float(config.pose.kappa_star)))
                rec.log(P["kappa_floor"], rr.Scalars(float(config.pose.kappa_floor)))
            if result.trajectory is not None:
                rec.log(P["ee"], rerun_transform(result.trajectory[f]), rr.TransformAxes3D(axis_length=0.04))
            src = int(clip.source_frame[f])
            if ep is not None and src >= 0:
                rec.log(P["truth_ee"], rerun_transform(ep.world_T_ee[src]), rr.TransformAxes3D(axis_length=0.025))
            if truth and 0 <= src < ep.num_frames:
                rec.log(TRUE_RGB, rr.Image(ep.rgb[src]))
            if report is not None and f < len(report.translation_error) and np.isfinite(report.translation_error[f]):
                rec.log(P["translation_error"], rr.Scalars(1000.0 * float(report.translation_error[f])))
                rec.log(P["rotation_error"], rr.Scalars(float(np.degrees(report.rotation_error[f]))))
            for text in events_by_frame.get(f, []):
                level = "ERROR" if ("lost" in text or "failed" in text) else "WARN" if "re-ground" in text else "INFO"
                rec.log(P["events"], rr.TextLog(text, level=level))
        if replay_states is None and replay and ep is not None and result.actions_joints is not None:
            replay_states = _replay_states(ep, result)
        if replay_states:
            _log_replay(rec, replay_states)
        _log_actions(rec, result)
        rec.flush()
    finally:
        rec.disconnect()  # closes the file sink: writes the footer and releases the file
    return path


def _log_static_trajectory(rec: rr.RecordingStream, result: AIDSResult) -> None:
    if result.trajectory is None:
        return
    P = AIDS_ENTITY_PATHS
    positions = result.trajectory[:, :3, 3]
    sources = _sources(result)
    colors = [_rgb255(FALLBACK_COLOR if s != "registration" else ACCEPTED_COLOR) for s in sources]
    rec.log(P["trajectory"], rr.LineStrips3D([positions], colors=[_rgb255(ACCEPTED_COLOR)], radii=0.0015), static=True)
    rec.log(P["poses"], rr.Points3D(positions, colors=colors, radii=0.006,
                                    labels=[f"{t}: {s}" for t, s in enumerate(sources)]), static=True)


def _log_static_grasps(rec: rr.RecordingStream, result: AIDSResult, config: AIDSConfig) -> None:
    if result.grasp is None:
        return
    P = AIDS_ENTITY_PATHS
    candidates = grasp_candidates(result)
    keep = best_ranked(candidates, result, config)
    if len(keep):
        strips = [gripper_wireframe(candidates.poses[i], candidates.widths[i]).reshape(4, 2, 3) for i in keep]
        rec.log(P["candidates"], rr.LineStrips3D(np.concatenate(strips), colors=[_rgb255(CANDIDATE_COLOR)],
                                                 radii=0.0006), static=True)
    chosen = gripper_wireframe(result.grasp.pose, result.grasp.width).reshape(4, 2, 3)
    rec.log(P["chosen"], rr.LineStrips3D(chosen, colors=[_rgb255(CHOSEN_COLOR)], radii=0.0015), static=True)


def _log_actions(rec: rr.RecordingStream, result: AIDSResult) -> None:
    """Action k (joint targets, gripper command) at "replay_step" k + 1, the state it commands."""
    if result.actions_joints is None:
        return
    rec.reset_time()
    for k, (joints, opening) in enumerate(zip(result.actions_joints, result.actions_gripper)):
        rec.set_time("replay_step", sequence=k + 1)
        rec.log(AIDS_ENTITY_PATHS["actions_joints"], rr.Scalars(np.asarray(joints, dtype=np.float64)))
        rec.log(AIDS_ENTITY_PATHS["actions_gripper"], rr.Scalars(float(opening)))


def _log_replay(rec: rr.RecordingStream, states: list) -> None:
    arm = default_arm()
    joints = np.stack([s.joints for s in states])
    gripper = np.array([s.gripper for s in states])
    poses = arm.link_poses(joints, gripper)
    rec.reset_time()  # the replay has its own clock: it must not inherit the last "frame"
    for name, mesh in arm.link_meshes.items():
        color = FIXED_COLORS["gripper" if name in GRIPPER_LINKS else "arm"]
        rec.log(f"{AIDS_ENTITY_PATHS['arm']}/{name}",
                rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.faces,
                          vertex_normals=mesh.vertex_normals, albedo_factor=[*color, 0.6]), static=True)
    for k in range(len(states)):
        rec.set_time("replay_step", sequence=k)
        for name in arm.link_meshes:
            rec.log(f"{AIDS_ENTITY_PATHS['arm']}/{name}", rerun_transform(poses[name][k]))


# ----------------------------------------------------------------------------- meshcat

ROOT = "aids"
POINT_SIZE = 0.008
TRIAD_SCALE = 0.035
KEYPOINT_SIZE = 0.006


def triad_segments(color, scale: float = TRIAD_SCALE) -> tuple[np.ndarray, np.ndarray]:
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
    half = width / 2 + _FINGERS.finger_thickness / 2
    tip = FINGERTIP_BEYOND_EE
    base = tip - _FINGERS.finger_length
    parts = {
        "left_finger": ([_FINGERS.finger_width, _FINGERS.finger_thickness, _FINGERS.finger_length],
                        [0.0, -half, (base + tip) / 2]),
        "right_finger": ([_FINGERS.finger_width, _FINGERS.finger_thickness, _FINGERS.finger_length],
                         [0.0, half, (base + tip) / 2]),
        "palm": ([_FINGERS.finger_width, 2 * half + _FINGERS.finger_thickness, _FINGERS.palm_thickness],
                 [0.0, 0.0, base - _FINGERS.palm_thickness / 2]),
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
        for t, (pose, source) in enumerate(zip(result.trajectory, _sources(result))):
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
        for rank, i in enumerate(best_ranked(candidates, result, config)):
            wire = gripper_wireframe(candidates.poses[i], candidates.widths[i])
            vis[f"{ROOT}/grasps/candidate_{rank:02d}"].set_object(_segments_object(wire, color=CANDIDATE_COLOR))
        for part, (extents, pose) in _chosen_boxes(result.grasp.pose, result.grasp.width).items():
            node = vis[f"{ROOT}/grasps/chosen/{part}"]
            node.set_object(g.Box(extents.tolist()), g.MeshLambertMaterial(color=hex_color(CHOSEN_COLOR)))
            node.set_transform(pose)
    if replay_states is None:
        replay_states = _replay_states(episode, result)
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


# ----------------------------------------------------------------------------- matplotlib


def gate_plot(result: AIDSResult, config: AIDSConfig | None = None) -> Figure:
    """s_t (top) and ds_t (bottom) per frame with tau and -delta (default: `result.config`'s), and the
    gate's events.

    s_t is drawn as measured, before the gate acted; each event is a cross on it in the event's color
    (red re-ground, blue re-anchor, gray lost). ds_t compares s_t with the anchors in use after frame
    t-1's intervention (1 after a re-ground that found EE pixels), not with the s_{t-1} drawn: see
    `aids.gated_tracker`.
    """
    if result.gate is None:
        raise ValueError(f"no gated track to plot (AIDS {result.status} at {result.stage}: {result.reason})")
    config = config_of(result, config)
    gate = result.gate
    frames = np.arange(len(gate.retention))
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(frames, gate.retention, "o-", color="tab:blue", label="$s_t$ (retention)")
    top.axhline(config.gate.tau, color="tab:blue", ls="--", lw=1, label=f"$\\tau$ = {config.gate.tau:g}")
    bottom.plot(frames, gate.drop, "o-", color="tab:orange", label="$\\Delta s_t$ (drop)")
    bottom.axhline(-config.gate.delta, color="tab:orange", ls="--", lw=1, label=f"$-\\delta$ = {-config.gate.delta:g}")
    seen = set()
    for event in gate.events:
        color = EVENT_COLORS.get(event.kind, (0, 0, 0))
        label = event.kind if event.kind not in seen else None
        seen.add(event.kind)
        for ax in (top, bottom):
            ax.axvline(event.frame, color=color, alpha=0.25, lw=3)
        top.plot([event.frame], [event.retention], "x", color=color, ms=8, mew=2, label=label)
    top.set_ylim(-0.05, 1.08)
    bottom.set_ylim(-1.08, 0.3)
    top.set_ylabel("$s_t$")
    bottom.set_ylabel("$\\Delta s_t$")
    bottom.set_xlabel("frame")
    bottom.set_xticks(frames)
    top.legend(fontsize=7, loc="lower left", ncol=3)
    bottom.legend(fontsize=7, loc="lower left", ncol=2)
    counts = {k: sum(e.kind == k for e in gate.events) for k in EVENT_COLORS}
    top.set_title("dual-criterion gate: " + ", ".join(f"{n} {k}" for k, n in counts.items()), fontsize=9)
    return fig


def pose_error_plot(report: EpisodeReport, kappa_star: float | None = None, kappa_floor: float | None = None) -> Figure:
    """Per-frame EE translation error (mm) and rotation error (deg) against the truth; frames whose pose
    came from the fallback are shaded orange; with the result kept, kappa_t below, with kappa* and the
    kappa floor (those given, else the result's `config`; none drawn when neither is there)."""
    t_err = 1000.0 * np.asarray(report.translation_error)
    r_err = np.degrees(np.asarray(report.rotation_error))
    frames = np.arange(len(t_err))
    result = report.result
    rows = 3 if result is not None and result.estimates else 2
    fig = Figure(figsize=(7.0, 1.7 * rows + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    axes[0].plot(frames, t_err, "o-", color=ACCEPTED_COLOR)
    axes[0].set_ylabel("translation (mm)")
    axes[1].plot(frames, r_err, "o-", color=FALLBACK_COLOR)
    axes[1].set_ylabel("rotation (deg)")
    if result is not None and result.recovered is not None:
        for t, source in enumerate(result.recovered.source):
            if source != "registration":
                for ax in axes:
                    ax.axvspan(t - 0.4, t + 0.4, color=FALLBACK_COLOR, alpha=0.2, lw=0)
    if rows == 3:
        kappa = result.kappa
        axes[2].plot(np.arange(len(kappa)), kappa, "o-", color="0.3", label="$\\kappa_t$")
        pose = result.config.pose if result.config is not None else None
        kappa_star = kappa_star if kappa_star is not None or pose is None else pose.kappa_star
        kappa_floor = kappa_floor if kappa_floor is not None or pose is None else pose.kappa_floor
        if kappa_star is not None:
            axes[2].axhline(kappa_star, color="0.6", ls="--", lw=1, label=f"$\\kappa^*$ = {kappa_star:g}")
        if kappa_floor is not None:
            axes[2].axhline(kappa_floor, color="tab:red", ls=":", lw=1, label=f"floor = {kappa_floor:g}")
        axes[2].set_ylim(-0.05, 1.05)
        axes[2].set_ylabel("$\\kappa_t$")
        axes[2].legend(fontsize=7, loc="lower left")
    axes[-1].set_xlabel("frame (a fake is scored against the frame it was faked from)")
    axes[-1].set_xticks(frames)
    median_t = np.nanmedian(t_err) if np.isfinite(t_err).any() else np.nan
    axes[0].set_title(f"{report.task} seed {report.seed}, fault {report.fault}: success {report.success}, "
                      f"median {median_t:.1f} mm (orange = fallback frames)", fontsize=9)
    return fig


def fault_gallery(episode: Episode, faults: list[str] | tuple[str, ...], strength: float = 1.0,
                  fault_seed: int = 0, panel_inches: float = 1.1) -> Figure:
    """One row per fault: the frames AIDS would see (as `faulty_clip` makes them), each titled with the
    original frame it shows ("fake" for a collapsed frame); a dropped frame leaves the row one short."""
    clips = [faulty_clip(episode, fault, strength, fault_seed) for fault in faults]
    columns = max(len(c.rgb) for c in clips)
    fig = Figure(figsize=(panel_inches * columns, panel_inches * 1.2 * len(faults) + 0.3), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(faults), columns))
    for row, (fault, clip) in enumerate(zip(faults, clips)):
        for col in range(columns):
            ax = axes[row, col]
            ax.set_xticks([])
            ax.set_yticks([])
            if col >= len(clip.rgb):
                ax.set_axis_off()
                continue
            ax.imshow(clip.rgb[col], interpolation="nearest")
            src = int(clip.source_frame[col])
            changed = src != col or not np.array_equal(clip.rgb[col], episode.rgb[src])
            name = "fake" if src < 0 else f"src {src}"
            ax.set_title(f"{col}: {name}", fontsize=6, color="tab:red" if changed else "black")
        axes[row, 0].set_ylabel(fault, fontsize=8)
        axes[row, -1].text(1.05, 0.5, clip.description, transform=axes[row, -1].transAxes, fontsize=6,
                           va="center", ha="left", wrap=True)
    fig.suptitle(f"{episode.instruction}: faults at strength {strength:g} (red = changed frame)", fontsize=8)
    return fig


def _overlay(ax, rgb: np.ndarray, mask: np.ndarray, color, alpha: float = 0.55) -> None:
    ax.imshow(rgb, interpolation="nearest")
    layer = np.zeros(mask.shape + (4,))
    layer[mask] = (*color, alpha)
    ax.imshow(layer, interpolation="nearest")


def grounding_plot(rgb0: np.ndarray, result: AIDSResult) -> Figure:
    """Frame 0 and the grounded masks: target, end effector and place (if any), with point counts."""
    if result.grounding is None:
        raise ValueError(f"no grounding to plot (AIDS {result.status} at {result.stage}: {result.reason})")
    objects = result.grounding.objects()
    fig = Figure(figsize=(1.9 * (len(objects) + 1), 2.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(objects) + 1))
    axes[0].imshow(rgb0, interpolation="nearest")
    parsed = result.grounding.instruction
    axes[0].set_title(f"frame 0: task {parsed.task}", fontsize=7)
    colors = {"target": (0.1, 0.9, 0.9), "ee": (1.0, 1.0, 0.0), "place": (0.2, 1.0, 0.2)}
    for ax, obj in zip(axes[1:], objects):
        _overlay(ax, rgb0, obj.mask, colors.get(obj.role, (1, 1, 1)))
        state = f"{len(obj.points)} points" if obj.found else obj.reason
        ax.set_title(f"{obj.role}: {obj.name}\n{state}", fontsize=7)
    for ax in axes:
        ax.set_axis_off()
    return fig


def mask_strip(frames, result: AIDSResult) -> Figure:
    """Every frame AIDS saw with the gate's EE mask (yellow), its reliable keypoints (dots) and, in the
    title, s_t (as measured, before the gate acted) and the gate's event there. `frames`: (F, H, W, 3),
    an Episode or a FaultyClip (the frames AIDS saw)."""
    if result.gate is None:
        raise ValueError(f"no gated track to plot (AIDS {result.status} at {result.stage}: {result.reason})")
    rgb = clip_view(frames).rgb
    gate = result.gate
    F = len(rgb)
    fig = Figure(figsize=(1.5 * F, 1.9), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, F))
    events = {e.frame: e for e in gate.events}
    for t, ax in enumerate(axes):
        _overlay(ax, rgb[t], gate.masks[t], (1.0, 1.0, 0.0), 0.45)
        uv = np.asarray(gate.keypoints[t]).reshape(-1, 2)
        ax.scatter(uv[:, 0], uv[:, 1], s=3, c=[CHOSEN_COLOR], linewidths=0)
        kind = events[t].kind if t in events else ""
        ax.set_title(f"{t}: s={gate.retention[t]:.2f}\n{kind}", fontsize=7,
                     color=EVENT_COLORS.get(kind, (0, 0, 0)))
        ax.set_axis_off()
    return fig


def grasp_plot(result: AIDSResult, config: AIDSConfig | None = None, candidates: GraspCandidates | None = None) -> Figure:
    """Top (x-y) and side (x-z) views of the target cloud with the best-ranked candidates' closing lines
    (blue; default: the pipeline's `result.grasp_candidates`), the chosen grasp (lime, thick) and the
    reference EE position (teal star)."""
    config = config_of(result, config)
    if result.grounding is None or result.grasp is None:
        raise ValueError("this result has no grasp (a reach or slide task, or AIDS failed before the grasp)")
    candidates = candidates if candidates is not None else grasp_candidates(result)
    keep = best_ranked(candidates, result, config)
    points = result.grounding.target.points
    reference = result.trajectory[result.grasp_frame, :3, 3]
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (i, j), name in zip(axes, ((0, 1), (0, 2)), ("top view (x, y)", "side view (x, z)")):
        ax.scatter(points[:, i], points[:, j], s=4, c="0.6", label="target points")
        for k in keep:
            c = candidates.contacts[k]
            ax.plot(c[:, i], c[:, j], "-", color=CANDIDATE_COLOR, lw=0.8, alpha=0.6)
        wire = gripper_wireframe(result.grasp.pose, result.grasp.width).reshape(4, 2, 3)
        for seg in wire:
            ax.plot(seg[:, i], seg[:, j], "-", color=CHOSEN_COLOR, lw=2.5)
        ax.plot(*result.grasp.pose[[i, j], 3], "o", color="olivedrab", label="chosen grasp center")
        ax.plot(reference[i], reference[j], "*", color=ACCEPTED_COLOR, ms=12, label=f"reference (frame {result.grasp_frame})")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=6, loc="best")
    fig.suptitle(f"{len(candidates)} candidates (best {len(keep)} drawn); chosen: width {1000 * result.grasp.width:.0f} mm, "
                 f"quality {result.grasp.quality:.2f}, cost {result.grasp.cost:.3f}", fontsize=8)
    return fig


# ----------------------------------------------------------------------------- pure functions for widgets


def _nan_median(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64)
    return float(np.median(x[np.isfinite(x)])) if np.isfinite(x).any() else float("nan")


def extract_with(episode: Episode, tau: float = 0.5, delta: float = 0.3, kappa_star: float = 0.9,
                 eps_t: float = 0.3, eps_R: float = 1.0, fault: str = "none", strength: float = 1.0,
                 fault_seed: int = 0, variant: str = "full", base: AIDSConfig | None = None,
                 kappa_floor: float = 0.5) -> dict:
    """Run AIDS on `episode` with these thresholds and one fault; plain numbers for a widget or a test.

    tau, delta: the gate (re-anchor when s_t < tau, re-ground when ds_t < -delta); kappa_star, eps_t (m),
    eps_R (rad): the fallback's temporal check; kappa_floor: fits below it are rejected whatever the jump;
    fault / strength / fault_seed: `aids.faults.inject_fault` as `run_on_episode` applies it; variant: a
    key of `aids.evaluate.VARIANTS` applied on top; base: the config whose other fields are kept.

    Returns a dict: success, status, stage, reason, median_translation_error_m, median_rotation_error_deg,
    events (strings), gate_events (GateEvent list), reground_frames, reanchor_frames, lost_frames,
    fallback_frames (poses from the fallback), floor_frames (rejected by the kappa floor), checked_frames
    (went through the temporal check), num_frames, seconds, config (also `result.config`), report
    (EpisodeReport with its result), result, clip (the FaultyClip).
    """
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; choose one of {', '.join(VARIANTS)}")
    config = (base or AIDSConfig()).with_(gate={"tau": float(tau), "delta": float(delta)},
                                          pose={"kappa_star": float(kappa_star), "eps_t": float(eps_t),
                                                "eps_R": float(eps_R), "kappa_floor": float(kappa_floor)})
    config = config.with_(**VARIANTS[variant])
    clip = faulty_clip(episode, fault, strength, fault_seed)
    report = run_on_episode(episode, config, fault, strength, fault_seed, keep_result=True)
    result = report.result
    gate_events = list(result.gate.events) if result.gate is not None else []
    sources = _sources(result)
    return {
        "success": bool(report.success),
        "status": result.status,
        "stage": result.stage,
        "reason": result.reason,
        "median_translation_error_m": _nan_median(report.translation_error),
        "median_rotation_error_deg": float(np.degrees(_nan_median(report.rotation_error))),
        "events": list(result.events),
        "gate_events": gate_events,
        "reground_frames": [e.frame for e in gate_events if e.kind == "re-ground"],
        "reanchor_frames": [e.frame for e in gate_events if e.kind == "re-anchor"],
        "lost_frames": [e.frame for e in gate_events if e.kind == "lost"],
        "fallback_frames": [t for t, s in enumerate(sources) if s != "registration"],
        "floor_frames": floor_rejected_frames(result, config.pose.fallback, config.pose.kappa_floor),
        "checked_frames": temporal_check_frames(result, config.pose.kappa_star, config.pose.fallback,
                                                config.pose.kappa_floor),
        "num_frames": len(clip.rgb),
        "seconds": float(report.seconds),
        "config": config,
        "report": report,
        "result": result,
        "clip": clip,
    }


def describe(outcome: dict) -> str:
    """A few lines summarizing an `extract_with` outcome (what the widget prints)."""
    lines = [f"success: {outcome['success']}   status: {outcome['status']}"
             + (f" at {outcome['stage']}: {outcome['reason']}" if outcome["status"] != "ok" else ""),
             (f"median EE error: {1000 * outcome['median_translation_error_m']:.1f} mm, "
              f"{outcome['median_rotation_error_deg']:.1f} deg   ({outcome['seconds']:.2f} s)"),
             (f"re-ground at {outcome['reground_frames']}, re-anchor at {outcome['reanchor_frames']}, "
              f"EE lost at {outcome['lost_frames']}"),
             (f"below the kappa floor at {outcome['floor_frames']}, temporal check on frames "
              f"{outcome['checked_frames']}, fallback poses at {outcome['fallback_frames']}")]
    return "\n".join(lines)


def fault_table_summary(table: dict, baseline: str = "full", clean: str = "none") -> str:
    """Sentences comparing each variant of an `aids.evaluate.fault_table` with the baseline variant, fault by
    fault, and saying how much of a variant's deficit already shows on clean clips (computed from the table,
    so it says what this run measured)."""
    if baseline not in table:
        raise ValueError(f"the table has no {baseline!r} variant")
    sentences = []
    for name, row in table.items():
        if name == baseline:
            continue
        parts = [f"{fault} {row[fault]['success_rate']:.0%} vs {table[baseline][fault]['success_rate']:.0%}"
                 for fault in row]
        sentence = f"Success of '{name}' vs '{baseline}': " + ", ".join(parts)
        deficits = [f for f in row if table[baseline][f]["success_rate"] > row[f]["success_rate"]]
        clean_gap = (table[baseline][clean]["success_rate"] - row[clean]["success_rate"]) if clean in row else 0.0
        if not deficits:
            sentence += f"; it does as well as '{baseline}' in every column of this run"
        elif clean_gap > 0:
            sentence += (f"; it already loses {clean_gap:.0%} on clean clips, so that much of its deficit under "
                         "the faults is not caused by them")
        elif clean in row:
            sentence += f"; on clean clips it does as well, so its deficits ({', '.join(deficits)}) come with the faults"
        sentences.append(sentence + ".")
    episodes = next(iter(table[baseline].values()))["episodes"]
    return " ".join(sentences) + (f" With {episodes} episodes per cell one episode moves a rate by "
                                  f"{1 / max(episodes, 1):.0%}: a sketch, not a measurement.")
