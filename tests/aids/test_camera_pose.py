"""Camera motion from tracked table points lifted with depth (RANSAC-Kabsch per frame)."""

import numpy as np
import pytest

from gem4d_lite.aids.camera_pose import background_queries, estimate_camera_poses, lift_pixels
from gem4d_lite.aids.config import CameraPoseConfig
from gem4d_lite.geometry.camera import project, transform_points, unproject
from gem4d_lite.geometry.se3 import geodesic_distance, invert_pose
from gem4d_lite.world.episode import make_episode


def _pose_errors(estimated, true):
    """Per-frame rotation error (deg) and camera-center error (m)."""
    rot = np.degrees(geodesic_distance(estimated[:, :3, :3], true[:, :3, :3]))
    return rot, np.linalg.norm(estimated[:, :3, 3] - true[:, :3, 3], axis=1)


def _table_tracks(ep):
    table = ep.track_owner == "table"
    return ep.tracks[:, table].astype(np.float64), ep.visible[:, table]


def _corrupt(tracks, rng, noise_px=0.5, outlier_fraction=0.2, noise_frame0=True):
    """Gaussian pixel noise on every track, and a fraction of tracks that wander off (3-12 px) after frame 0."""
    noisy = tracks + rng.normal(0.0, noise_px, tracks.shape)
    if not noise_frame0:
        noisy[0] = tracks[0]
    bad = rng.random(tracks.shape[1]) < outlier_fraction
    offsets = rng.uniform(3.0, 12.0, (tracks.shape[0] - 1, bad.sum(), 1)) * rng.choice([-1, 1], (1, bad.sum(), 2))
    noisy[1:, bad] += offsets
    return noisy


@pytest.fixture(scope="module")
def extra_episodes():
    return [make_episode(task, seed) for task, seed in [("pick_up_block", 0), ("slide_block_to_target", 1),
                                                        ("put_block_in_bin", 2)]]


def test_lifting_is_exact_on_the_table_and_drops_depth_edges(episodes_by_task):
    ep = episodes_by_task["put_block_in_bin"]
    uv, visible = _table_tracks(ep)
    for f in (0, ep.num_frames - 1):
        points, valid = lift_pixels(uv[f], ep.depth[f], ep.K)
        world = transform_points(ep.world_T_cam[f], points)
        truth = ep.track_points[f, ep.track_owner == "table"]
        usable = valid & visible[f]
        assert usable.sum() >= 0.85 * visible[f].sum()
        # inverse depth is affine on a plane: bilinear interpolation of it is exact (float32 depth)
        assert np.abs(world[usable] - truth[usable]).max() < 5e-3
        assert np.median(np.abs(world[usable] - truth[usable])) < 1e-4
    # a pixel between the block's top (5 cm up) and the table behind it is dropped
    name = ep.task_objects["block"]
    mask = ep.instance[0] == ep.instance_names.index(name)
    rows, cols = np.nonzero(mask)
    top = rows.min()
    edge = np.array([[cols[rows == top].mean(), top - 0.5]])
    assert not lift_pixels(edge, ep.depth[0], ep.K)[1][0]
    assert not lift_pixels(np.array([[-1.0, 10.0], [10.0, 63.5]]), ep.depth[0], ep.K)[1].any()  # outside


def test_exact_table_tracks_recover_every_camera_pose(episodes_by_task, extra_episodes):
    for ep in [*episodes_by_task.values(), *extra_episodes]:
        uv, visible = _table_tracks(ep)
        est = estimate_camera_poses(ep.world_T_cam[0], ep.K, ep.depth, uv, visible)
        rot, trans = _pose_errors(est.world_T_cam, ep.world_T_cam)
        # measured: <= 0.04 deg and <= 0.5 mm (the float32 depth and the few points near target disks)
        assert rot.max() < 0.2 and trans.max() < 3e-3, (ep.task, ep.seed, rot.max(), trans.max())
        assert not est.flagged.any() and est.inliers[1:].min() >= 25
        # the camera really moved: the task is not trivial
        moved, _ = _pose_errors(ep.world_T_cam[-1:], ep.world_T_cam[:1])
        assert moved[0] > 3.0


def test_noisy_episode_tracks_with_outliers_stay_near_a_degree_and_a_centimeter(episodes_by_task, extra_episodes):
    """0.5 px noise on every track (frame 0 too) and 20% of the tracks wandering 3-12 px off after frame 0.

    Only the episode's ~40 table tracks: the worst frame of a clip is limited by them (in-plane
    noise of ~8 mm per correspondence on the tilted table). Measured over 56 clip x noise draws:
    worst-frame rotation median 0.59 deg, p95 0.95, max 1.12; camera center median 4.5 mm, max 10.6.
    """
    worst_rot, worst_trans = [], []
    for i, ep in enumerate([*episodes_by_task.values(), *extra_episodes]):
        uv, visible = _table_tracks(ep)
        noisy = _corrupt(uv, np.random.default_rng(i))
        est = estimate_camera_poses(ep.world_T_cam[0], ep.K, ep.depth, noisy, visible)
        rot, trans = _pose_errors(est.world_T_cam, ep.world_T_cam)
        worst_rot.append(rot.max())
        worst_trans.append(trans.max())
        assert not est.flagged.any()
    assert max(worst_rot) < 1.25 and max(worst_trans) < 0.012, (worst_rot, worst_trans)
    assert np.mean(worst_rot) < 0.75


def _synthetic_tracks(ep, queries):
    """Exact tracks of the queried table pixels: lift with frame-0 depth, project with the true cameras."""
    v, u = queries[:, 1].astype(int), queries[:, 0].astype(int)
    world = transform_points(ep.world_T_cam[0], unproject(queries.astype(np.float64), ep.depth[0][v, u], ep.K))
    tracks = np.zeros((ep.num_frames, len(queries), 2))
    visible = np.zeros((ep.num_frames, len(queries)), dtype=bool)
    H, W = ep.depth.shape[1:]
    for f in range(ep.num_frames):
        uv, z = project(transform_points(invert_pose(ep.world_T_cam[f]), world), ep.K)
        tracks[f] = uv
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= W - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= H - 1)
        ui, vi = np.clip(np.round(uv[:, 0]).astype(int), 0, W - 1), np.clip(np.round(uv[:, 1]).astype(int), 0, H - 1)
        visible[f] = inside & (np.abs(ep.depth[f][vi, ui] - z) < 0.01)
    return tracks, visible


def test_background_queries_lie_on_the_table_away_from_the_masks(episodes_by_task):
    config = CameraPoseConfig()
    for ep in episodes_by_task.values():
        exclude = ep.instance[0] >= 2  # arm, gripper and objects
        q = background_queries(ep.rgb[0], ep.depth[0], ep.K, ep.world_T_cam[0], exclude, 64, np.random.default_rng(0))
        assert q.shape == (64, 2) and q.dtype == np.float32
        u, v = q[:, 0].astype(int), q[:, 1].astype(int)
        assert np.all(ep.instance[0][v, u] == ep.instance_names.index("table"))
        assert len(np.unique(q, axis=0)) == len(q)
        ys, xs = np.nonzero(exclude)
        gap = np.abs(q[:, None, :] - np.stack([xs, ys], 1)[None]).max(-1).min(1)  # Chebyshev distance, px
        assert gap.min() > config.mask_margin
        b = config.border
        assert q.min() >= b and q.max() <= ep.depth.shape[1] - 1 - b
        again = background_queries(ep.rgb[0], ep.depth[0], ep.K, ep.world_T_cam[0], exclude, 64,
                                   np.random.default_rng(0))
        assert np.array_equal(q, again)


def test_queries_tracked_with_noise_recover_the_camera(episodes_by_task):
    """The intended use: 64 table queries, tracks with 0.5 px noise after frame 0 and 20% outliers."""
    worst = []
    for i, ep in enumerate(episodes_by_task.values()):
        q = background_queries(ep.rgb[0], ep.depth[0], ep.K, ep.world_T_cam[0], ep.instance[0] >= 2, 64,
                               np.random.default_rng(i))
        tracks, visible = _synthetic_tracks(ep, q)
        noisy = _corrupt(tracks, np.random.default_rng(10 + i), noise_frame0=False)
        est = estimate_camera_poses(ep.world_T_cam[0], ep.K, ep.depth, noisy, visible)
        rot, trans = _pose_errors(est.world_T_cam, ep.world_T_cam)
        worst.append((rot.max(), trans.max()))
    worst = np.array(worst)
    # measured over 56 clip x noise draws: worst frame median 0.33 deg, max 0.56; 3.0 mm, max 5.0 mm
    assert worst[:, 0].max() < 0.8 and worst[:, 1].max() < 0.008, worst


def test_too_few_tracks_keep_the_previous_pose_and_flag_the_frame(episodes_by_task):
    ep = episodes_by_task["reach_target"]
    uv, visible = _table_tracks(ep)
    visible = visible.copy()
    keep = np.nonzero(visible[5])[0][:3]
    visible[5] = False
    visible[5, keep] = True  # 3 < min_points tracks survive in frame 5
    est = estimate_camera_poses(ep.world_T_cam[0], ep.K, ep.depth, uv, visible)
    assert est.flagged_frames == [5] and est.points[5] <= 3
    assert np.array_equal(est.world_T_cam[5], est.world_T_cam[4])
    rot, _ = _pose_errors(est.world_T_cam, ep.world_T_cam)
    assert rot[np.arange(ep.num_frames) != 5].max() < 0.2
    # a tracker that loses every point: every later frame flagged, all holding the calibration
    lost = estimate_camera_poses(ep.world_T_cam[0], ep.K, ep.depth, uv, np.zeros_like(visible))
    assert lost.flagged_frames == list(range(1, ep.num_frames))
    assert np.array_equal(lost.world_T_cam, np.repeat(ep.world_T_cam[:1], ep.num_frames, 0))


def test_bad_input_raises(episodes_by_task):
    ep = episodes_by_task["reach_target"]
    uv, visible = _table_tracks(ep)
    with pytest.raises(ValueError, match="tracks must be"):
        estimate_camera_poses(ep.world_T_cam[0], ep.K, ep.depth, uv[:-1], visible[:-1])
    with pytest.raises(ValueError, match="visible must be"):
        estimate_camera_poses(ep.world_T_cam[0], ep.K, ep.depth, uv, visible[:, :-1])
    with pytest.raises(ValueError, match="world_T_cam0"):
        estimate_camera_poses(np.full((4, 4), np.nan), ep.K, ep.depth, uv, visible)
