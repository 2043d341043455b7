"""AIDS in rerun: `log_aids` writes what AIDS extracted from a clip to a recording (.rrd) on the "frame"
timeline, with the extracted actions and the replayed arm on their own "replay_step" timeline and, when the
frames AIDS saw are not the episode's, the true frames beside them (entity paths: `AIDS_ENTITY_PATHS`,
`TRUE_RGB`; the shared conventions: `viz.aids_views`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.pipeline import AIDSResult
from gem4d_lite.eval.aids_evaluate import EpisodeReport
from gem4d_lite.eval.aids_readout import best_ranked, config_of, grasp_candidates, pose_sources
from gem4d_lite.eval.aids_readout import replay_states as replay_states_of
from gem4d_lite.viz.aids_views import (ACCEPTED_COLOR, CANDIDATE_COLOR, CHOSEN_COLOR, EVENT_COLORS, FALLBACK_COLOR,
                                       MAX_CANDIDATES, TRUTH_COLOR, ClipView, clip_view, event_frame, gripper_wireframe,
                                       lift_keypoints, rgb255)
from gem4d_lite.viz.plots import frame_point_cloud
from gem4d_lite.viz.rerun_log import IMAGE, RERUN_PIXEL_OFFSET, rerun_transform
from gem4d_lite.world.arm import GRIPPER_LINKS, default_arm
from gem4d_lite.world.assets import FIXED_COLORS
from gem4d_lite.world.episode import Episode
from gem4d_lite.world.robot_description import ARM_JOINTS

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
        rec.log(P[key], rr.SeriesLines(names=name, colors=[rgb255(color)], widths=width), static=True)
    for kind, color in EVENT_COLORS.items():
        rec.log(f"{P['marker']}/{kind}", rr.SeriesPoints(names=kind, colors=[rgb255(color)], markers="cross",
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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    truth = ep is not None and not isinstance(episode_or_frames, Episode)
    rec = rr.RecordingStream(recording_name)
    rec.save(path, default_blueprint=aids_blueprint(truth))
    try:
        _log_static(rec, clip, result, config)
        F = len(clip.rgb)
        events_by_frame: dict[int, list[str]] = {}
        for text in result.events:
            frame = event_frame(text)
            events_by_frame.setdefault(frame if frame is not None else F - 1, []).append(text)
        for f in range(F):
            rec.set_time("frame", sequence=f)
            _log_frame(rec, f, clip, result, config, report, truth)
            for text in events_by_frame.get(f, []):
                level = "ERROR" if ("lost" in text or "failed" in text) else "WARN" if "re-ground" in text else "INFO"
                rec.log(AIDS_ENTITY_PATHS["events"], rr.TextLog(text, level=level))
        if replay_states is None and replay and ep is not None and result.actions_joints is not None:
            replay_states = replay_states_of(ep, result)
        if replay_states:
            _log_replay(rec, replay_states)
        _log_actions(rec, result)
        rec.flush()
    finally:
        rec.disconnect()  # closes the file sink: writes the footer and releases the file
    return path


def _log_static(rec: rr.RecordingStream, clip: ClipView, result: AIDSResult, config: AIDSConfig) -> None:
    """The recording's name, the camera intrinsics, the series styles, frame 0's cloud, the paths and the grasps."""
    P, ep = AIDS_ENTITY_PATHS, clip.episode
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
                                                (1, "EE mask", (*rgb255(FIXED_COLORS["gripper"]), 140))]),
            static=True)
    _log_series_styles(rec)
    if ep is not None:
        points, colors = frame_point_cloud(ep, 0)
        rec.log(P["cloud"], rr.Points3D(points, colors=colors, radii=0.003), static=True)
        rec.log(P["truth_trajectory"], rr.LineStrips3D([ep.world_T_ee[:, :3, 3]], colors=[rgb255(TRUTH_COLOR)],
                                                       radii=0.0015), static=True)
    _log_static_trajectory(rec, result)
    _log_static_grasps(rec, result, config)


def _log_frame(rec: rr.RecordingStream, f: int, clip: ClipView, result: AIDSResult, config: AIDSConfig,
               report: EpisodeReport | None, truth: bool) -> None:
    """Frame f: the image, the camera, the gate's mask, keypoints and signals, kappa, the EE poses, the errors."""
    P, ep, gate = AIDS_ENTITY_PATHS, clip.episode, result.gate
    rec.log(P["rgb"], rr.Image(clip.rgb[f]))
    if result.world_T_cam is not None:
        rec.log(P["camera"], rerun_transform(result.world_T_cam[f]))
    if gate is not None:
        rec.log(P["ee_mask"], rr.SegmentationImage(gate.masks[f].astype(np.uint8)))
        uv = np.asarray(gate.keypoints[f], dtype=np.float64).reshape(-1, 2)
        rec.log(P["keypoints_2d"], rr.Points2D(uv + RERUN_PIXEL_OFFSET, colors=[rgb255(CHOSEN_COLOR)], radii=0.6))
        if clip.depth is not None and clip.K is not None and result.world_T_cam is not None:
            lifted = lift_keypoints(uv, clip.depth[f], clip.K, result.world_T_cam[f])
            rec.log(P["keypoints_3d"], rr.Points3D(lifted, colors=[rgb255(CHOSEN_COLOR)], radii=0.003))
        rec.log(P["retention"], rr.Scalars(float(gate.retention[f])))
        rec.log(P["drop"], rr.Scalars(float(gate.drop[f])))
        rec.log(P["tau"], rr.Scalars(float(config.gate.tau)))
        rec.log(P["minus_delta"], rr.Scalars(float(-config.gate.delta)))
        for event in gate.events:
            if event.frame == f:
                rec.log(f"{P['marker']}/{event.kind}", rr.Scalars(float(event.retention)))
    if result.estimates and f < len(result.estimates):
        rec.log(P["kappa"], rr.Scalars(float(result.kappa[f])))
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


def _log_static_trajectory(rec: rr.RecordingStream, result: AIDSResult) -> None:
    if result.trajectory is None:
        return
    P = AIDS_ENTITY_PATHS
    positions = result.trajectory[:, :3, 3]
    sources = pose_sources(result)
    colors = [rgb255(FALLBACK_COLOR if s != "registration" else ACCEPTED_COLOR) for s in sources]
    rec.log(P["trajectory"], rr.LineStrips3D([positions], colors=[rgb255(ACCEPTED_COLOR)], radii=0.0015), static=True)
    rec.log(P["poses"], rr.Points3D(positions, colors=colors, radii=0.006,
                                    labels=[f"{t}: {s}" for t, s in enumerate(sources)]), static=True)


def _log_static_grasps(rec: rr.RecordingStream, result: AIDSResult, config: AIDSConfig) -> None:
    if result.grasp is None:
        return
    P = AIDS_ENTITY_PATHS
    candidates = grasp_candidates(result)
    keep = best_ranked(candidates, result, config, MAX_CANDIDATES)
    if len(keep):
        strips = [gripper_wireframe(candidates.poses[i], candidates.widths[i]).reshape(4, 2, 3) for i in keep]
        rec.log(P["candidates"], rr.LineStrips3D(np.concatenate(strips), colors=[rgb255(CANDIDATE_COLOR)],
                                                 radii=0.0006), static=True)
    chosen = gripper_wireframe(result.grasp.pose, result.grasp.width).reshape(4, 2, 3)
    rec.log(P["chosen"], rr.LineStrips3D(chosen, colors=[rgb255(CHOSEN_COLOR)], radii=0.0015), static=True)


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
