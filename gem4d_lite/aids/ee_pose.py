"""EE pose by CAD registration: the FoundationPose stand-in of AIDS (paper section 3.3).

FoundationPose renders the CAD model from ~40 viewpoints x in-plane rotations, refines every
hypothesis and ranks them with a learned score. The lite version does the same with geometry
only: rigid registration of the gripper's CAD mesh to the EE point cloud seen in one frame.

1. Hypotheses. `approach_directions` unit vectors on a Fibonacci sphere (both poles included,
   so "straight down", the usual approach, is always one) x `yaw_hypotheses` rotations about
   the approach axis, spread over [0, pi) only: the gripper looks the same after a rotation of
   pi about its approach axis (the two fingers swap); 14 x 12 = 168 by default. Each is
   placed so that the centroid of the CAD surface the camera would see from that orientation
   (faces weighted by their cosine to the camera, as a depth image samples them) lies on the
   observed centroid, like FoundationPose's "translation from the mask center". The camera
   position comes from `view`; without one the camera is assumed above the table (world +z).
   Placing the plain CAD centroid instead leaves a ~2 cm offset that ICP often cannot undo.
2. Coarse ICP on all hypotheses at once (vectorized over hypotheses), on a subsample of
   `coarse_points` observed points, with the CAD at the middle opening. Correspondences: the
   nearest CAD sample of each observed point, read from a precomputed voxel grid (an O(1)
   lookup instead of a KD-tree query); those farther than a trim distance (shrinking from
   `trim_start` to `trim_end`) get weight 0. Update: point-to-plane (one Gauss-Newton step on
   the tangent planes of the matched samples; the gripper is made of flat faces, so this
   converges in a few iterations) or point-to-point (Kabsch), `icp_method`. After
   `prune_after` iterations the `prune_keep` best hypotheses go on, at every opening.
3. The `refine_top_k` best distinct coarse poses are refined at every opening in `openings`:
   `icp_iterations` more voxel-grid iterations on all points, then `exact_iterations` with
   exact nearest neighbours (KD-tree).
4. Scores, as Open3D reports them (`evaluate_registration`): fitness = fraction of observed
   points within `inlier_distance` of the model; inlier RMSE = RMS distance over those
   inliers. The winner maximizes the confidence

       kappa = fitness * (1 - inlier_rmse / inlier_distance) * min(1, M / full_support_points)

   in [0, 1]: a cloud that only partly fits, fits loosely, or has few points (M) scores less.
   Distances are to the CAD samples (2 mm apart), so a perfect fit still has an RMSE of
   ~0.8 mm and kappa ~0.86; a table patch or noise scores below ~0.25 (tests/aids/test_ee_pose.py).
   With a `CameraView` that has depth, kappa is further multiplied by (1 - free-space
   violation): the fraction of camera-facing model surface that would float in front of what
   the camera saw (render-and-compare in miniature). Poses within `tie_tolerance` of the best
   kappa are tied (the cloud cannot tell them apart, e.g. fingers hidden behind a block, where
   the hand box fits either way up); the tie goes to the pose nearest `init_pose`, else to the
   one approaching most steeply downward (a tabletop prior). The winner's opening estimates
   the gripper state.

Tracking: with `init_pose` (the previous frame's pose) the registration first refines it
alone (as it is, and re-placed on the cloud); if that reaches kappa >= `track_kappa` it is
returned at once (mode "tracked", ~4x cheaper), otherwise the global search runs with those
two poses among its hypotheses (mode "global").

Fewer than `min_points` observed points: no registration is attempted; the estimate has
status "too_few_points", kappa 0, and holds `init_pose` (or a top-down placeholder at the
points' centroid). Callers should treat `not estimate.ok` as "no registration".
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from gem4d_lite.aids.cad_model import CadModels, cad_models
from gem4d_lite.aids.config import PoseConfig
from gem4d_lite.aids.free_space import CameraView, free_space_violation
from gem4d_lite.aids.icp import apply_poses, icp, registration_scores
from gem4d_lite.geometry.se3 import geodesic_distance, invert_pose, make_pose, rotation_z

TOP_DOWN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # EE z down, y along world x


@dataclass
class EEPoseEstimate:
    """One registration result. world_T_ee (4, 4); distances in meters; opening in meters."""

    world_T_ee: np.ndarray
    kappa: float  # confidence in [0, 1] (formula in the module docstring)
    fitness: float  # fraction of observed points within inlier_distance of the model
    inlier_rmse: float  # meters, RMS distance over the inliers (inlier_distance when there are none)
    opening: float  # the CAD opening that fit best (a gripper-state estimate)
    num_points: int  # observed points used
    status: str = "ok"  # "ok" or "too_few_points"
    seconds: float = 0.0  # wall time of the registration
    details: dict = field(default_factory=dict)  # hypotheses tried, iterations run

    @property
    def ok(self) -> bool:
        return self.status == "ok"


# ----------------------------------------------------------------------------- hypotheses


def approach_directions(count: int) -> np.ndarray:
    """(count, 3) unit vectors on a Fibonacci sphere from straight down (first) to straight up (last)."""
    if count < 1:
        raise ValueError(f"need at least one approach direction, got {count}")
    if count == 1:
        return np.array([[0.0, 0.0, -1.0]])
    z = np.linspace(-1.0, 1.0, count)
    phi = np.arange(count) * np.pi * (3.0 - np.sqrt(5.0))  # golden angle
    r = np.sqrt(np.clip(1.0 - z**2, 0.0, 1.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)


@lru_cache(maxsize=8)
def hypothesis_rotations(directions: int, yaws: int) -> np.ndarray:
    """(directions * yaws, 3, 3) world_R_ee: EE z along each approach direction, yaws over [0, pi) about it."""
    rotations = []
    for z_axis in approach_directions(directions):
        helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        y0 = helper - np.dot(helper, z_axis) * z_axis
        y0 /= np.linalg.norm(y0)
        base = np.stack([np.cross(y0, z_axis), y0, z_axis], -1)  # columns x, y, z
        for k in range(yaws):
            rotations.append(base @ rotation_z(np.pi * k / yaws))
    rotations = np.stack(rotations)
    rotations.setflags(write=False)  # cached: shared by every call
    return rotations


def confidence(fitness: np.ndarray, inlier_rmse: np.ndarray, num_points: int, config: PoseConfig) -> np.ndarray:
    """kappa = fitness * (1 - rmse / inlier_distance) * min(1, M / full_support_points), in [0, 1]."""
    fit_quality = np.clip(1.0 - np.asarray(inlier_rmse) / config.inlier_distance, 0.0, 1.0)
    support = min(1.0, num_points / config.full_support_points)
    return np.clip(np.asarray(fitness) * fit_quality * support, 0.0, 1.0)


# ----------------------------------------------------------------------------- registration


def _subsample(points: np.ndarray, max_points: int) -> np.ndarray:
    """At most max_points of points (M, 3), evenly spread over the array order (deterministic)."""
    if len(points) <= max_points:
        return points
    return points[np.linspace(0, len(points) - 1, max_points).round().astype(int)]


def _symmetric_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Rotation angle (...,) between Ra and Rb (..., 3, 3), the smaller of Rb and Rb turned by pi about its z.

    From traces: cos(angle) = (tr(Ra^T Rb) - 1) / 2, and Rz(pi) = diag(-1, -1, 1) flips the
    signs of the first two diagonal entries of Ra^T Rb. (ee_pose_error is the precise version.)
    """
    M = np.swapaxes(Ra, -1, -2) @ Rb
    d = np.diagonal(M, axis1=-2, axis2=-1)
    trace = np.maximum(d.sum(-1), d[..., 2] - d[..., 0] - d[..., 1])
    return np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0))


def _distinct(poses: np.ndarray, order: np.ndarray, count: int, min_translation: float,
              min_rotation: float) -> list[int]:
    """The first `count` indices in `order` whose poses (H, 4, 4) differ (beyond the pi symmetry) from those kept."""
    world = invert_pose(poses)
    same = ((np.linalg.norm(world[:, None, :3, 3] - world[None, :, :3, 3], axis=-1) < min_translation)
            & (_symmetric_angle(world[:, None, :3, :3], world[None, :, :3, :3]) < min_rotation))  # (H, H)
    kept: list[int] = []
    for i in order:
        if not same[i, kept].any():
            kept.append(int(i))
            if len(kept) == count:
                break
    return kept


def _break_tie(world_T_ee: np.ndarray, kappa: np.ndarray, init_pose: np.ndarray | None, tolerance: float) -> int:
    """Index of the winner among poses (H, 4, 4) with confidences (H,).

    Poses within `tolerance` of the best kappa count as tied: the cloud cannot tell them apart
    (typically the fingers are hidden and the hand box alone fits either way up). The tie goes
    to the pose nearest `init_pose` (continuity; cost = meters + 0.1 * radians) or, without
    one, to the pose whose approach axis points most steeply down (a tabletop prior; cost = the
    world z of the approach axis). Among poses that cost about the same (the same pose at
    different openings), the higher kappa wins.
    """
    tied = np.nonzero(kappa >= kappa.max() - tolerance)[0]
    if init_pose is not None:
        init_pose = np.asarray(init_pose, dtype=np.float64)
        cost = (np.linalg.norm(world_T_ee[tied, :3, 3] - init_pose[:3, 3], axis=1)
                + 0.1 * _symmetric_angle(world_T_ee[tied, :3, :3], init_pose[:3, :3]))
    else:
        cost = world_T_ee[tied, 2, 2]
    near = tied[cost <= cost.min() + 0.005]
    return int(near[np.argmax(kappa[near])])


def _too_few(points: np.ndarray, init_pose: np.ndarray | None, config: PoseConfig, models: CadModels) -> EEPoseEstimate:
    """The flagged estimate for too small a cloud: kappa 0, init_pose or a top-down placeholder at the centroid."""
    middle = len(models.openings) // 2
    if init_pose is not None:
        pose = np.asarray(init_pose, dtype=np.float64).copy()
    else:
        center = points.mean(axis=0) if len(points) else np.zeros(3)
        pose = make_pose(TOP_DOWN, center - TOP_DOWN @ models.centroid(middle))
    return EEPoseEstimate(pose, 0.0, 0.0, config.inlier_distance, models.openings[middle], len(points),
                          status="too_few_points",
                          details={"reason": f"{len(points)} observed points < min_points {config.min_points}"})


def _coarse_search(local: np.ndarray, models: CadModels, num_points: int, config: PoseConfig,
                   toward_camera: np.ndarray | None) -> np.ndarray:
    """Steps 1-2: every hypothesis through the coarse ICP; the `refine_top_k` best distinct ee_T_local (K, 4, 4).

    local: (M, 3) observed points relative to their centroid. toward_camera: (3,) world unit
    vector to the camera, or None.
    """
    middle = len(models.openings) // 2
    R = hypothesis_rotations(config.approach_directions, config.yaw_hypotheses)
    seen = models.visible_centroids(R, toward_camera, middle)  # (H, 3) what the camera would see of the CAD...
    starts = invert_pose(make_pose(R, -np.einsum("hij,hj->hi", R, seen)))  # ...goes onto the cloud's centroid
    points = _subsample(local, config.coarse_points)
    which = np.full(len(starts), middle)
    lookup = lambda q: models.nearest_approx(q, which[: len(q)])  # noqa: E731
    trims = np.linspace(config.trim_start, config.trim_end, config.coarse_iterations)
    coarse = icp(points, starts, lookup, trims[: config.prune_after], config.icp_method)
    _, _, dist = lookup(apply_poses(coarse, points))
    kappa = confidence(*registration_scores(dist, config.inlier_distance), num_points, config)
    survivors = coarse[np.argsort(-kappa, kind="stable")[: config.prune_keep]]
    # the survivors go on at every opening, so that a closed (or wide open) gripper converges too
    which = np.repeat(np.arange(len(models.openings)), len(survivors))
    coarse = icp(points, np.tile(survivors, (len(models.openings), 1, 1)),
                 lambda q: models.nearest_approx(q, which), trims[config.prune_after:], config.icp_method)
    _, _, dist = models.nearest_approx(apply_poses(coarse, points), which)
    kappa = confidence(*registration_scores(dist, config.inlier_distance), num_points, config)
    return coarse[_distinct(coarse, np.argsort(-kappa, kind="stable"), config.refine_top_k,
                            config.distinct_translation, config.distinct_rotation)]


@dataclass
class _Scored:
    """Refined candidates: world_T_ee (C, 4, 4), opening index, fitness, RMSE, kappa, free-space violation (C,)."""

    world_T_ee: np.ndarray
    which: np.ndarray
    fitness: np.ndarray
    rmse: np.ndarray
    kappa: np.ndarray
    violation: np.ndarray


def _refine_and_score(local: np.ndarray, center: np.ndarray, chosen: np.ndarray, models: CadModels,
                      config: PoseConfig, view: CameraView | None) -> _Scored:
    """Steps 3-4: refine ee_T_local poses (K, 4, 4) at every opening, then score them exactly."""
    openings = models.openings
    which = np.repeat(np.arange(len(openings)), len(chosen))
    fine = np.tile(chosen, (len(openings), 1, 1))
    fine_trims = np.linspace(config.trim_fine_start, config.trim_end, config.icp_iterations)
    fine = icp(local, fine, lambda q: models.nearest_approx(q, which), fine_trims, config.icp_method)
    fine = icp(local, fine, lambda q: models.nearest(q, which), np.full(config.exact_iterations, config.trim_end),
               config.icp_method)
    _, _, dist = models.nearest(apply_poses(fine, local), which)
    fitness, rmse = registration_scores(dist, config.inlier_distance)
    kappa = confidence(fitness, rmse, len(local), config)
    world_T_ee = invert_pose(fine)
    world_T_ee[:, :3, 3] += center
    violation = np.zeros(len(fine))
    if view is not None and view.depth is not None:  # best first; stop once none left can reach the penalized best
        best_penalized = -1.0
        for i in np.argsort(-kappa, kind="stable"):
            if kappa[i] < best_penalized - config.tie_tolerance:
                break
            violation[i] = free_space_violation(world_T_ee[i:i + 1], which[i:i + 1], models, view,
                                                config.free_space_margin)[0]
            best_penalized = max(best_penalized, kappa[i] * (1.0 - violation[i]))
        kappa = kappa * (1.0 - violation)
    return _Scored(world_T_ee, which, fitness, rmse, kappa, violation)


def _init_hypotheses(init_pose: np.ndarray, center: np.ndarray, models: CadModels,
                     toward_camera: np.ndarray | None) -> np.ndarray:
    """ee_T_local (2, 4, 4) from the previous pose: as it is, and turned the same way but moved onto the cloud."""
    as_is = np.asarray(init_pose, dtype=np.float64).copy()
    as_is[:3, 3] -= center
    R = as_is[:3, :3]
    seen = models.visible_centroids(R[None], toward_camera, len(models.openings) // 2)[0]
    return invert_pose(np.stack([as_is, make_pose(R, -R @ seen)]))


def _track(local: np.ndarray, poses: np.ndarray, models: CadModels, config: PoseConfig) -> np.ndarray:
    """The coarse ICP schedule for a few ee_T_local poses (K, 4, 4) only (the tracking shortcut)."""
    which = np.full(len(poses), len(models.openings) // 2)
    trims = np.linspace(config.trim_start, config.trim_end, config.coarse_iterations)
    return icp(_subsample(local, config.coarse_points), poses, lambda q: models.nearest_approx(q, which), trims,
               config.icp_method)


def register_ee(observed_points: np.ndarray, config: PoseConfig = PoseConfig(), init_pose: np.ndarray | None = None,
                openings: tuple[float, ...] | None = None, view: CameraView | None = None) -> EEPoseEstimate:
    """Register the EE CAD model to an observed EE point cloud (M, 3), world meters (see the module docstring).

    init_pose: optional (4, 4) world_T_ee, e.g. the previous frame's pose. It is refined first
    (as it is, and moved onto the cloud's centroid); if that reaches kappa >= `track_kappa`
    the estimate is returned at once (tracking, as FoundationPose's tracking mode), otherwise
    the global search runs with these two poses added to its hypotheses.
    openings: gripper openings (meters) at which the CAD is tried (default `config.openings`); the best
        one is reported.
    view: optional CameraView of the frame; with it kappa also checks free space (see CameraView).
    Non-finite points are dropped. Fewer than `config.min_points` points: a kappa-0 estimate
    with status "too_few_points" (never an exception).
    """
    start = time.perf_counter()
    points = np.asarray(observed_points, dtype=np.float64).reshape(-1, 3)
    points = points[np.all(np.isfinite(points), axis=1)]
    openings = tuple(float(o) for o in (config.openings if openings is None else openings))
    if not openings:
        raise ValueError("openings must name at least one gripper opening")
    if init_pose is not None and np.asarray(init_pose).shape != (4, 4):
        raise ValueError(f"init_pose must be (4, 4), got {np.asarray(init_pose).shape}")
    models = cad_models(openings, config.cad_spacing)
    if len(points) < config.min_points:
        estimate = _too_few(points, init_pose, config, models)
        estimate.seconds = time.perf_counter() - start
        return estimate
    points = _subsample(points, config.max_points)
    center = points.mean(axis=0)
    local = points - center  # work around the centroid: better conditioned, same result

    toward_camera = np.array([0.0, 0.0, 1.0])  # no view: a camera above the table, the tabletop setting
    if view is not None:
        toward_camera = np.asarray(view.world_T_cam, dtype=np.float64)[:3, 3] - center
        toward_camera /= np.linalg.norm(toward_camera)
    mode, scored = "global", None
    if init_pose is not None:
        from_init = _track(local, _init_hypotheses(init_pose, center, models, toward_camera), models, config)
        scored = _refine_and_score(local, center, from_init, models, config, view)
        if scored.kappa.max() >= config.track_kappa:
            mode = "tracked"
    if mode == "global":
        chosen = _coarse_search(local, models, len(points), config, toward_camera)
        if init_pose is not None:
            chosen = np.concatenate([chosen, from_init])
        scored = _refine_and_score(local, center, chosen, models, config, view)
    best = _break_tie(scored.world_T_ee, scored.kappa, init_pose, config.tie_tolerance)
    details = {"mode": mode, "refined": len(scored.kappa),
               "kappa_per_opening": {o: float(scored.kappa[scored.which == i].max()) for i, o in enumerate(openings)},
               "free_space_violation": float(scored.violation[best])}
    return EEPoseEstimate(scored.world_T_ee[best], float(scored.kappa[best]), float(scored.fitness[best]),
                          float(scored.rmse[best]), openings[scored.which[best]], len(points), "ok",
                          time.perf_counter() - start, details)


# ----------------------------------------------------------------------------- evaluation


def ee_pose_error(estimate: EEPoseEstimate | np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(translation error m, rotation error rad) of an estimate against the true world_T_ee (4, 4).

    The rotation error is the smaller of the errors to `truth` and to `truth` turned by pi about
    its approach (z) axis, the gripper's symmetry (the EE origin lies on that axis, so the
    translation error is the same for both).
    """
    pose = estimate.world_T_ee if isinstance(estimate, EEPoseEstimate) else np.asarray(estimate, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    translation = float(np.linalg.norm(pose[:3, 3] - truth[:3, 3]))
    flipped = truth[:3, :3] @ rotation_z(np.pi)
    rotation = min(float(geodesic_distance(pose[:3, :3], truth[:3, :3])),
                   float(geodesic_distance(pose[:3, :3], flipped)))
    return translation, rotation
