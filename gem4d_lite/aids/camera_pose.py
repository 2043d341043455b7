"""Camera motion from the video itself: tracked background points + depth -> world_T_cam per frame.

In the paper the geometry foundation model estimates the camera of every generated frame.
The kit recovers it from what AIDS already has: 2D tracks of static background points (the
table) and a depth map per frame. For frame t:

1. lift the tracked pixels of frame 0 and frame t with their frame's depth
   (`lift_pixels`: bilinear in inverse depth, exact on a plane such as the table; a pixel whose
   four neighbors straddle a depth edge is dropped, as is one outside the image);
2. the static points satisfy X_0 = cam0_T_camt X_t, so RANSAC-Kabsch
   (`geometry.registration.ransac_rigid`) between the frame-t and frame-0 points in camera
   coordinates gives cam0_T_camt, robust to wrong tracks; it is refit on the inliers with
   inverse-variance weights (`lifting_spread`: a pixel error lifts to a larger 3D error where
   the camera sees the table at a grazing angle);
3. world_T_cam_t = world_T_cam0 @ cam0_T_camt, from the frame-0 calibration.

Why 3D-3D and not the reprojection error (PnP)? The table is a plane seen through a narrow
field of view over a small camera motion: a rotation and a translation of the camera then move
its image almost alike, so pixel noise trades one for the other (tried: 0.5 px noise gave
1-4 degrees with a PnP refinement, against 0.4-0.8 with the depth-based fit, which pins the
distance to the table).

A frame with fewer than `min_points` usable tracks (or RANSAC inliers) keeps the previous
frame's pose and is flagged: a documented degraded result, not a silent guess.
`background_queries` picks the pixels to track: on the table (world z near 0 after lifting),
textured (Shi-Tomasi corners first) and away from the masks of the arm and the objects.
Units: meters, pixels (u, v) = (column, row).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gem4d_lite.aids.config import CameraPoseConfig
from gem4d_lite.geometry.camera import depth_to_points, unproject
from gem4d_lite.geometry.registration import kabsch, ransac_rigid


@dataclass
class CameraPoseEstimate:
    """Estimated camera poses world_T_cam (F, 4, 4) with per-frame support.

    points (F,): tracks usable in frame 0 and frame t; inliers (F,): RANSAC inliers among them;
    rms (F,): m, 3D residual over the inliers; flagged (F,): too few points, previous pose kept.
    Frame 0 is the given calibration (points = inliers = usable tracks in frame 0).
    """

    world_T_cam: np.ndarray
    points: np.ndarray
    inliers: np.ndarray
    rms: np.ndarray
    flagged: np.ndarray

    @property
    def flagged_frames(self) -> list[int]:
        return np.nonzero(self.flagged)[0].tolist()


def lift_pixels(uv: np.ndarray, depth: np.ndarray, K: np.ndarray,
                max_depth_jump: float = CameraPoseConfig.max_depth_jump) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (N, 3) m of pixels uv (N, 2) and a validity mask (N,) bool.

    Depth is interpolated bilinearly in inverse depth (1/z is affine in (u, v) on a plane, so a
    planar surface is lifted exactly). Invalid: outside the image, non-finite, or the four
    neighbors' depths differ by more than `max_depth_jump` (relative), i.e. a depth edge.
    """
    uv = np.asarray(uv, dtype=np.float64)
    depth = np.asarray(depth, dtype=np.float64)
    H, W = depth.shape
    u, v = uv[:, 0], uv[:, 1]
    valid = np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
    u0 = np.clip(np.floor(np.where(valid, u, 0)), 0, W - 2).astype(int)
    v0 = np.clip(np.floor(np.where(valid, v, 0)), 0, H - 2).astype(int)
    du, dv = np.where(valid, u, 0) - u0, np.where(valid, v, 0) - v0
    corners = np.stack([depth[v0, u0], depth[v0, u0 + 1], depth[v0 + 1, u0], depth[v0 + 1, u0 + 1]], 1)
    valid &= np.all(np.isfinite(corners) & (corners > 0), 1)
    corners = np.where(valid[:, None], corners, 1.0)
    valid &= corners.max(1) - corners.min(1) <= max_depth_jump * corners.min(1)
    weights = np.stack([(1 - du) * (1 - dv), du * (1 - dv), (1 - du) * dv, du * dv], 1)
    z = 1.0 / np.sum(weights / corners, 1)
    return unproject(uv, z, np.asarray(K, dtype=np.float64)), valid


def lifting_spread(uv: np.ndarray, depth: np.ndarray, K: np.ndarray,
                   max_depth_jump: float = CameraPoseConfig.max_depth_jump) -> np.ndarray:
    """(N,) m^2 per px^2: how far a lifted point moves when its pixel moves, ||dX/du||^2 + ||dX/dv||^2.

    A track error of sigma px lifts to a 3D error of about sigma * sqrt(spread) m: small where the
    surface faces the camera, large where the camera looks at it at a grazing angle (the far
    table) or across a depth edge (infinite there).
    """
    uv = np.asarray(uv, dtype=np.float64)
    center, ok = lift_pixels(uv, depth, K, max_depth_jump)
    spread = np.zeros(len(uv))
    for step in ([1.0, 0.0], [0.0, 1.0]):
        shifted, ok_shift = lift_pixels(uv + step, depth, K, max_depth_jump)
        back, ok_back = lift_pixels(uv - np.array(step), depth, K, max_depth_jump)
        # one-sided difference at the image border or a depth edge on one side
        diff = np.where(ok_shift[:, None], shifted - center, center - back)
        spread += np.where(ok_shift | ok_back, np.sum(diff**2, 1), np.inf)
    return np.where(ok, spread, np.inf)


def estimate_camera_poses(world_T_cam0: np.ndarray, K: np.ndarray, depth: np.ndarray, tracks: np.ndarray,
                          visible: np.ndarray, config: CameraPoseConfig = CameraPoseConfig(),
                          rng: np.random.Generator | None = None) -> CameraPoseEstimate:
    """world_T_cam (F, 4, 4) of every frame from background tracks (F, N, 2) px, visible (F, N), depth (F, H, W) m.

    world_T_cam0 (4, 4) is the frame-0 calibration and K (3, 3) the intrinsics. Tracks must
    belong to static scene points (e.g. `background_queries` on the table). See the module docstring.
    """
    depth = np.asarray(depth, dtype=np.float64)
    tracks = np.asarray(tracks, dtype=np.float64)
    visible = np.asarray(visible, dtype=bool)
    if depth.ndim != 3:
        raise ValueError(f"depth must be (F, H, W), got shape {depth.shape}")
    F = depth.shape[0]
    if tracks.ndim != 3 or tracks.shape[0] != F or tracks.shape[2] != 2:
        raise ValueError(f"tracks must be (F={F}, N, 2), got shape {tracks.shape}")
    if visible.shape != tracks.shape[:2]:
        raise ValueError(f"visible must be {tracks.shape[:2]}, got shape {visible.shape}")
    world_T_cam0 = np.asarray(world_T_cam0, dtype=np.float64)
    if world_T_cam0.shape != (4, 4) or not np.all(np.isfinite(world_T_cam0)):
        raise ValueError(f"world_T_cam0 must be a finite (4, 4) pose, got shape {world_T_cam0.shape}")
    rng = rng if rng is not None else np.random.default_rng(config.seed)

    poses = np.repeat(world_T_cam0[None], F, 0)
    points, inliers = np.zeros(F, dtype=int), np.zeros(F, dtype=int)
    rms, flagged = np.zeros(F), np.zeros(F, dtype=bool)
    cam0_points, ok0 = lift_pixels(tracks[0], depth[0], K, config.max_depth_jump)
    ok0 &= visible[0]
    points[0] = inliers[0] = int(ok0.sum())
    spread0 = lifting_spread(tracks[0], depth[0], K, config.max_depth_jump) if config.weighted_refit else None
    for t in range(1, F):
        camt_points, ok = lift_pixels(tracks[t], depth[t], K, config.max_depth_jump)
        ok &= ok0 & visible[t]
        points[t] = int(ok.sum())
        if points[t] < config.min_points:
            poses[t], flagged[t] = poses[t - 1], True
            continue
        cam0_T_camt, inlier = ransac_rigid(camt_points[ok], cam0_points[ok], config.inlier_distance, rng,
                                           iterations=config.ransac_iterations)
        inliers[t] = int(inlier.sum())
        if inliers[t] < config.min_points:
            poses[t], flagged[t] = poses[t - 1], True
            continue
        src, dst = camt_points[ok][inlier], cam0_points[ok][inlier]
        if config.weighted_refit:  # inverse-variance weights of the lifted points (both frames)
            spread = spread0[ok][inlier] + lifting_spread(tracks[t][ok][inlier], depth[t], K, config.max_depth_jump)
            if np.all(np.isfinite(spread)) and np.all(spread > 0):
                cam0_T_camt = kabsch(src, dst, weights=1.0 / spread)
        residual = src @ cam0_T_camt[:3, :3].T + cam0_T_camt[:3, 3] - dst
        rms[t] = float(np.sqrt(np.mean(np.sum(residual**2, 1))))
        poses[t] = world_T_cam0 @ cam0_T_camt
    return CameraPoseEstimate(poses, points, inliers, rms, flagged)


def background_queries(rgb0: np.ndarray, depth0: np.ndarray, K: np.ndarray, world_T_cam0: np.ndarray,
                       exclude_mask: np.ndarray | None, count: int, rng: np.random.Generator,
                       config: CameraPoseConfig = CameraPoseConfig()) -> np.ndarray:
    """Up to `count` query pixels (M, 2) float32 (u, v) on the table in frame 0, for the point tracker.

    Candidates: pixels whose lifted world point lies within config.table_height m of z = 0,
    at least config.mask_margin px away from `exclude_mask` (H, W) bool (arm, gripper, objects)
    and config.border px from the image border. Shi-Tomasi corners (cv2.goodFeaturesToTrack)
    come first, as LK tracks them best; random candidates fill up the rest. M < count only when
    fewer candidate pixels exist.
    """
    depth0 = np.asarray(depth0, dtype=np.float64)
    H, W = depth0.shape
    world = depth_to_points(depth0, K, world_T_cam0)
    candidate = np.abs(world[..., 2]) < config.table_height
    if exclude_mask is not None:
        exclude = np.asarray(exclude_mask, dtype=np.uint8)
        if exclude.shape != (H, W):
            raise ValueError(f"exclude_mask must be ({H}, {W}), got shape {exclude.shape}")
        side = 2 * config.mask_margin + 1
        candidate &= cv2.dilate(exclude, np.ones((side, side), np.uint8)) == 0
    b = config.border
    candidate[:b], candidate[H - b:], candidate[:, :b], candidate[:, W - b:] = False, False, False, False
    if count <= 0 or not candidate.any():
        return np.zeros((0, 2), np.float32)
    gray = cv2.cvtColor(np.asarray(rgb0, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    corners = cv2.goodFeaturesToTrack(gray, maxCorners=count, qualityLevel=0.01, minDistance=2,
                                      mask=candidate.astype(np.uint8))
    chosen = np.zeros((0, 2)) if corners is None else corners.reshape(-1, 2).round()
    taken = np.zeros_like(candidate)
    taken[chosen[:, 1].astype(int), chosen[:, 0].astype(int)] = True
    rest = np.argwhere(candidate & ~taken)[:, ::-1]  # (u, v)
    fill = rest[rng.permutation(len(rest))[:max(count - len(chosen), 0)]]
    return np.concatenate([chosen, fill]).astype(np.float32)[:count]
