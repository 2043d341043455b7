"""AIDS end to end: frames + depth + instruction -> EE trajectory -> joint actions.

    result = extract_actions(rgb, depth, K, world_T_cam0, instruction, start_joints)

Replaying the actions in the simulator is evaluation (`gem4d_lite.eval.replay.replay_actions`).

The robot knows its own joints at the start (`start_joints`) and the first camera pose is
calibrated (`world_T_cam0`); everything after frame 0 is read from the video. A failure at any
step gives `status == "failed"` with the step and the reason; nothing fails silently.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from gem4d_lite.aids.camera_pose import background_queries, estimate_camera_poses
from gem4d_lite.aids.config import AIDSConfig, PoseConfig
from gem4d_lite.aids.ee_pose import EEPoseEstimate, register_ee
from gem4d_lite.aids.fallback import FramePose, RecoveredTrajectory, recover_trajectory
from gem4d_lite.aids.gated_tracker import GatedTrack, track_ee
from gem4d_lite.aids.grasp import GraspCandidates, SelectedGrasp, best_grasp, centered, sample_antipodal_grasps
from gem4d_lite.aids.grounding import GroundedObject, Grounding, ground_scene, lift_mask
from gem4d_lite.aids.inputs import LOST, camera_problem, clean_frames, frame_ranges, grounding_reasons
from gem4d_lite.aids.ik import JointTrajectory, trajectory_to_joints
from gem4d_lite.aids.point_tracker import track_points
from gem4d_lite.aids.shape_fit import block_cloud
from gem4d_lite.aids.trajectory import (Waypoints, build_waypoints, closer_of_symmetric, closest_frame, insert_push,
                                        insert_reach, smooth, unwrap_symmetry)
from gem4d_lite.world.arm import default_arm



@dataclass(frozen=True)
class GivenStages:
    """Stage outputs a caller supplies in place of AIDS's own estimates (the attribution's swaps).

    AIDS never reads the truth; an evaluation may pass it here to measure what one stage costs:
    world_T_ee (F, 4, 4) replaces the recovered EE trajectory; grasp (4, 4) world_T_ee replaces the
    grasp sampling and selection, object_center (3,) world m the target center that picks the grasp frame;
    place_point (3,) replaces the place's centroid; gripper (F,) m replaces the rule-based opening
    command of each video-frame waypoint. None keeps AIDS's own.
    """

    world_T_ee: np.ndarray | None = None
    grasp: np.ndarray | None = None
    object_center: np.ndarray | None = None
    place_point: np.ndarray | None = None
    gripper: np.ndarray | None = None


@dataclass
class AIDSResult:
    """Everything AIDS extracted; `status` is "ok" or "failed" (then `stage` and `reason` say why)."""

    status: str = "ok"
    stage: str = ""
    reason: str = ""
    task: str = ""
    grounding: Grounding | None = None
    world_T_cam: np.ndarray | None = None  # (F, 4, 4) used (estimated or given)
    gate: GatedTrack | None = None
    estimates: list[EEPoseEstimate | None] = field(default_factory=list)
    recovered: RecoveredTrajectory | None = None
    trajectory: np.ndarray | None = None  # (F, 4, 4) recovered EE poses, symmetry unwrapped
    config: AIDSConfig | None = None
    grasp_candidates: GraspCandidates | None = None
    grasp: SelectedGrasp | None = None
    grasp_frame: int | None = None
    num_grasp_candidates: int = 0
    waypoints: Waypoints | None = None  # smoothed, waypoint 0 = the start
    ik: JointTrajectory | None = None
    actions_joints: np.ndarray | None = None  # (A, 6) joint targets, one per step
    actions_gripper: np.ndarray | None = None  # (A,) opening commands, meters
    events: list[str] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def kappa(self) -> np.ndarray:
        return np.array([e.kappa if e is not None else 0.0 for e in self.estimates])

    def fail(self, stage: str, reason: str) -> "AIDSResult":
        self.status, self.stage, self.reason = "failed", stage, reason
        self.events.append(f"failed at {stage}: {reason}")
        return self


class _Timer:
    def __init__(self, result: AIDSResult, name: str):
        self.result, self.name = result, name

    def __enter__(self):
        self.start = time.perf_counter()

    def __exit__(self, *exc):
        self.result.seconds[self.name] = self.result.seconds.get(self.name, 0.0) + time.perf_counter() - self.start


def depth_consistent(mask: np.ndarray, depth: np.ndarray, band: float = PoseConfig.ee_depth_band) -> np.ndarray:
    """The mask (H, W) without pixels whose depth is more than `band` meters from the mask's median depth.

    A mask grown by blur or a wrong component picks up table pixels behind the gripper; their depth
    is far from the gripper's, and they would pull the registration and the centroid off.
    """
    valid = mask & (depth > 0)
    if not valid.any():
        return valid
    median = np.median(depth[valid])
    return valid & (np.abs(depth - median) <= band)


def _estimate_camera_motion(rgb, depth, K, world_T_cam0, grounding: Grounding, config: AIDSConfig,
                            rng: np.random.Generator, result: AIDSResult) -> bool:
    """Camera poses (F, 4, 4) from tracked table points into result.world_T_cam; False after a failure."""
    exclude = np.any([o.mask for o in grounding.objects()], axis=0)
    queries = background_queries(rgb[0], depth[0], K, world_T_cam0, exclude, config.camera_pose.background_tracks, rng,
                                 config.camera_pose)
    if len(queries) < config.camera_pose.min_points:
        result.fail("camera motion", f"only {len(queries)} table pixels to track")
        return False
    tracked = track_points(rgb, np.concatenate([np.zeros((len(queries), 1)), queries], 1), config.tracker)
    camera = estimate_camera_poses(world_T_cam0, K, depth, tracked.tracks, tracked.reliable(), config.camera_pose, rng)
    result.world_T_cam = camera.world_T_cam
    for t in camera.flagged_frames:
        result.events.append(f"frame {t}: camera pose kept from the previous frame (too few tracks)")
    return True


def _register_frames(depth, K, config: AIDSConfig, start_pose: np.ndarray, result: AIDSResult) -> list[FramePose]:
    """Register the EE CAD in every frame's gated mask; fills result.estimates, returns the FramePoses."""
    frame_poses, previous, reference = [], None, start_pose
    for t in range(len(depth)):
        mask = depth_consistent(result.gate.masks[t], depth[t], config.pose.ee_depth_band)
        points = lift_mask(mask, depth[t], K, result.world_T_cam[t])
        est = register_ee(points, config.pose, init_pose=previous)
        result.estimates.append(est)
        pose = None
        if est.ok:  # of the two equivalent gripper rotations, the one closer to the previous frame's
            pose = reference = closer_of_symmetric(est.world_T_ee, reference)
        frame_poses.append(FramePose(pose, est.kappa, points.mean(0) if len(points) else None))
        if est.ok and est.kappa >= config.pose.kappa_floor:  # tracking: seed the next frame with this fit
            previous = est.world_T_ee
    return frame_poses


def _grasp_candidates(target: GroundedObject, world_T_cam0: np.ndarray, config: AIDSConfig,
                      rng: np.random.Generator) -> tuple[GraspCandidates, np.ndarray]:
    """Grasp candidates on the target and its center (3,) world m.

    With a fitted block shape: on the fitted cube's model cloud (complete, exact normals), so the
    grasp does not depend on the depth, and only those within `fitted_center_tolerance` of the
    cube's center (the video's EE then picks the approach among them, not the grasp height: on
    estimated depth it sits 1.5-2.5 cm high at the grasp frame); otherwise on the lifted cloud,
    completed by symmetry.
    """
    if target.shape is not None and target.shape.kind == "block":
        points, normals = block_cloud(target.shape, config.shape)
        grasp_config = replace(config.grasp, complete_symmetry=False)
        center = np.array([target.shape.x, target.shape.y, config.shape.block_size / 2])
        candidates = sample_antipodal_grasps(points, grasp_config, rng, normals=normals)
        return centered(candidates, center, config.grasp.fitted_center_tolerance), center
    candidates = sample_antipodal_grasps(target.points, config.grasp, rng, viewpoint=world_T_cam0[:3, 3])
    return candidates, target.centroid


def _give_gripper(waypoints: Waypoints, gripper: np.ndarray) -> None:
    """Replace the opening of every "frame t" waypoint (and a "frame t (release)") by gripper[t] (m), in place."""
    for i, label in enumerate(waypoints.labels):
        if label.startswith("frame "):
            waypoints.gripper[i] = gripper[int(label.split()[1])]


def extract_actions(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, world_T_cam0: np.ndarray, instruction: str,
                    start_joints: np.ndarray, config: AIDSConfig = AIDSConfig(),
                    world_T_cam: np.ndarray | None = None, given: GivenStages = GivenStages()) -> AIDSResult:
    """Run AIDS on a clip. rgb (F, H, W, 3), depth (F, H, W) meters, K (3, 3), world_T_cam0 (4, 4).

    `world_T_cam` (F, 4, 4) is used only with config.camera_source == "true"; otherwise the camera
    motion is estimated from tracked table points. `given`: stage outputs that replace AIDS's own
    (see GivenStages; for attribution studies). Returns an AIDSResult (see its fields).
    """
    result = AIDSResult(config=config)
    rng = np.random.default_rng(config.seed)
    arm = default_arm()
    raw_depth = np.asarray(depth)
    rgb, depth = clean_frames(rgb, depth, result.events)
    grounding = _ground(rgb, depth, raw_depth, K, world_T_cam0, instruction, config, result)
    if grounding is None:
        return result
    with _Timer(result, "camera motion"):
        if not _camera_motion(rgb, depth, K, world_T_cam0, world_T_cam, grounding, config, rng, result):
            return result

    with _Timer(result, "gated tracking"):
        result.gate = track_ee(rgb, grounding.ee.mask, config.gate, config.tracker, config.segmentation, rng)
    for event in result.gate.events:
        result.events.append(f"frame {event.frame}: {event.kind} (s={event.retention:.2f}, ds={event.drop:+.2f}) "
                             f"{event.detail}")

    start_pose = arm.ee_pose(np.asarray(start_joints, dtype=np.float64))
    with _Timer(result, "EE pose"):
        if not _recover_ee(depth, K, config, start_pose, result):
            return result
    for t, reason in enumerate(result.recovered.reasons):
        if reason:
            result.events.append(f"frame {t}: pose rejected ({reason}) -> {result.recovered.source[t]}")
    result.trajectory = unwrap_symmetry(result.recovered.world_T_ee, start=start_pose)
    if given.world_T_ee is not None:
        result.trajectory = unwrap_symmetry(np.asarray(given.world_T_ee, dtype=np.float64), start=start_pose)
        result.events.append("EE trajectory given by the caller")

    with _Timer(result, "grasp"):
        if not _plan_waypoints(grounding, config, given, start_pose, rng, result):
            return result

    with _Timer(result, "IK"):
        result.ik = trajectory_to_joints(result.waypoints.world_T_ee[1:], arm, start_joints=start_joints,
                                         config=config.ik, seed=config.seed)
    result.actions_joints = result.ik.joints
    result.actions_gripper = result.waypoints.gripper[1:]
    if not result.ik.all_converged:
        labels = [result.waypoints.labels[i + 1] for i in result.ik.unreachable_frames]
        return result.fail("IK", f"unreachable waypoints: {', '.join(labels)}")
    return result


def _ground(rgb, depth, raw_depth, K, world_T_cam0, instruction: str, config: AIDSConfig,
            result: AIDSResult) -> Grounding | None:
    """The checked inputs, then the grounded scene of frame 0 (into result); None after a failure."""
    problem = camera_problem(K, world_T_cam0)
    if problem:
        result.fail("input", problem)
        return None
    lost0 = next((e for e in result.events if e.startswith("frame 0 ") and e.endswith(LOST)), "")
    if lost0 or not rgb[0].any():
        result.fail("input", lost0.removesuffix(LOST) if lost0 else "frame 0 is empty (all black)")
        return None
    with _Timer(result, "grounding"):
        try:
            grounding = ground_scene(rgb[0], depth[0], K, world_T_cam0, instruction, config.segmentation, config.shape)
        except ValueError as err:
            result.fail("grounding", str(err))
            return None
    result.grounding, result.task = grounding, grounding.instruction.task
    if not grounding.ok:
        result.fail("grounding", grounding_reasons(grounding, rgb, raw_depth, config))
        return None
    return grounding


def _camera_motion(rgb, depth, K, world_T_cam0, world_T_cam, grounding: Grounding, config: AIDSConfig,
                   rng: np.random.Generator, result: AIDSResult) -> bool:
    """result.world_T_cam (F, 4, 4): given (camera_source "true") or estimated; False after a failure."""
    F = len(rgb)
    if config.camera_source == "true":
        if world_T_cam is None or np.asarray(world_T_cam).shape != (F, 4, 4):
            raise ValueError(f"camera_source='true' needs world_T_cam of shape ({F}, 4, 4)")
        result.world_T_cam = np.asarray(world_T_cam, dtype=np.float64)
        if not np.isfinite(result.world_T_cam).all():
            result.fail("camera motion", "the given world_T_cam has non-finite entries")
            return False
        return True
    return _estimate_camera_motion(rgb, depth, K, world_T_cam0, grounding, config, rng, result)


def _recover_ee(depth, K, config: AIDSConfig, start_pose: np.ndarray, result: AIDSResult) -> bool:
    """Registration in every frame, then the fallback: result.recovered; False after a failure."""
    frame_poses = _register_frames(depth, K, config, start_pose, result)
    if frame_poses[0].world_T_ee is None:
        result.fail("EE pose", f"no EE registration on frame 0 ({result.estimates[0].status})")
        return False
    if config.pose.anchor_start:  # frame 0's EE is known from the joints: the fallback's offsets start there
        frame_poses[0] = FramePose(closer_of_symmetric(start_pose, frame_poses[0].world_T_ee), 1.0,
                                   frame_poses[0].mask_centroid)
    seen = [t for t in range(1, len(depth))
            if frame_poses[t].world_T_ee is not None or frame_poses[t].mask_centroid is not None]
    if not seen:
        result.fail("EE pose", "the end effector is lost in every frame after frame 0 "
                               "(no tracked keypoint, no mask, no registration)")
        return False
    result.recovered = recover_trajectory(frame_poses, config.pose)
    return True


def _choose_grasp(grounding: Grounding, config: AIDSConfig, given: GivenStages, rng: np.random.Generator,
                  result: AIDSResult) -> SelectedGrasp | None:
    """The grasp of a pick or put (given, or sampled and ranked) and its frame, into result; None on failure."""
    if given.grasp is not None:
        center = np.asarray(given.object_center if given.object_center is not None
                            else given.grasp[:3, 3], dtype=np.float64)
        result.grasp_frame = closest_frame(result.trajectory, center)
        result.events.append("grasp given by the caller")
        result.grasp = SelectedGrasp(np.asarray(given.grasp, dtype=np.float64), 0.0, 1.0, 0.0, -1)
        return result.grasp
    candidates, center = _grasp_candidates(grounding.target, result.world_T_cam[0], config, rng)
    result.grasp_candidates, result.num_grasp_candidates = candidates, len(candidates)
    if candidates.is_empty:
        result.fail("grasp", candidates.message)
        return None
    result.grasp_frame = closest_frame(result.trajectory, center)
    result.grasp = best_grasp(candidates, result.trajectory[result.grasp_frame], config.grasp)
    return result.grasp


def _insertions(grounding: Grounding, config: AIDSConfig, given: GivenStages, result: AIDSResult) -> np.ndarray:
    """The trajectory (F, 4, 4) with the reach or push insertion of a fitted target or block."""
    path, target_fit, task = result.trajectory, grounding.target.shape, result.task
    if task == "reach_target" and target_fit is not None and given.world_T_ee is None:
        target_point = np.array([target_fit.x, target_fit.y, config.shape.disk_height])
        path, k = insert_reach(result.trajectory, target_point, config.grasp.reach_height, config.grasp.reach_radius)
        if k >= 0:
            result.events.append(f"frame {k}: reach inserted above the fitted target")
    if task == "slide_block_to_target" and target_fit is not None and given.world_T_ee is None:
        path, moved = insert_push(path, config.grasp.push_height, config.grasp.push_below)
        if len(moved):
            result.events.append(f"frames {frame_ranges(moved.tolist())}: push height inserted")
    return path


def _plan_waypoints(grounding: Grounding, config: AIDSConfig, given: GivenStages, start_pose: np.ndarray,
                    rng: np.random.Generator, result: AIDSResult) -> bool:
    """Grasp, insertions, waypoints and smoothing: result.waypoints; False after a failure."""
    grasp = None
    if result.task in ("pick_up_block", "put_block_in_bin"):
        grasp = _choose_grasp(grounding, config, given, rng, result)
        if grasp is None:
            return False
    path = _insertions(grounding, config, given, result)
    place = grounding.place.centroid if grounding.place is not None else None
    if given.place_point is not None:
        place = np.asarray(given.place_point, dtype=np.float64)
    try:
        waypoints = build_waypoints(result.task, path, grasp.pose if grasp else None, result.grasp_frame,
                                    place, config.trajectory)
    except ValueError as err:  # e.g. a video that reaches the block only in its last frame
        result.fail("waypoints", str(err))
        return False
    if given.gripper is not None:
        _give_gripper(waypoints, np.asarray(given.gripper, dtype=np.float64))
    waypoints.world_T_ee[0] = start_pose  # the robot starts where it is
    result.waypoints = smooth(waypoints, config.trajectory.smoothing_subdivisions)
    return True
