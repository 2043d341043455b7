"""Exact tracks: Eq. 1 holds for them, and they agree with the rendered depth and ids."""

import numpy as np

from gem4d_lite.geometry.camera import transform_points
from gem4d_lite.geometry.correspondence import correspond, relative_camera_motion, scene_flow_in_camera


def _eq1_residual(ep) -> float:
    """Max |Eq. 1 prediction - stored track| over consecutive frames, in pixels (points in front)."""
    worst = 0.0
    for f in range(ep.num_frames - 1):
        cam_f = transform_points(np.linalg.inv(ep.world_T_cam[f]), ep.track_points[f].astype(np.float64))
        front = cam_f[:, 2] > 0.05
        R, T = relative_camera_motion(ep.world_T_cam[f], ep.world_T_cam[f + 1])
        flow = scene_flow_in_camera(ep.track_points[f].astype(np.float64), ep.track_points[f + 1].astype(np.float64),
                                    ep.world_T_cam[f + 1])
        pred, depth_next = correspond(ep.tracks[f][front].astype(np.float64), cam_f[front, 2], ep.K, R, T,
                                      flow[front])
        ok = depth_next > 0.05
        worst = max(worst, float(np.abs(pred[ok] - ep.tracks[f + 1][front][ok]).max()))
    return worst


def test_eq1_holds_on_rendered_tracks_for_every_task(episodes_by_task):
    for task, ep in episodes_by_task.items():
        residual = _eq1_residual(ep)
        assert residual < 2e-3, f"{task}: Eq. 1 residual {residual:.2e} px"


def test_eq1_with_the_wrong_scene_flow_fails(episodes_by_task):
    """Control: dropping dX (the object motion term) breaks Eq. 1 for moving points."""
    ep = episodes_by_task["pick_up_block"]
    moving = np.linalg.norm(ep.track_points[-1] - ep.track_points[0], axis=-1) > 0.05
    f = ep.num_frames - 2
    cam_f = transform_points(np.linalg.inv(ep.world_T_cam[f]), ep.track_points[f].astype(np.float64))
    R, T = relative_camera_motion(ep.world_T_cam[f], ep.world_T_cam[f + 1])
    pred, _ = correspond(ep.tracks[f][moving].astype(np.float64), cam_f[moving, 2], ep.K, R, T, None)
    assert np.abs(pred - ep.tracks[f + 1][moving]).max() > 0.5


def test_camera_motion_is_not_trivial(episodes_by_task):
    ep = episodes_by_task["reach_target"]
    R, T = relative_camera_motion(ep.world_T_cam[0], ep.world_T_cam[-1])
    angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    assert angle > 2.0 and np.linalg.norm(T) > 0.02


def test_visible_tracks_sit_on_the_rendered_depth(episodes_by_task):
    for task, ep in episodes_by_task.items():
        errors, same_id = [], []
        names = list(ep.instance_names)
        for f in range(ep.num_frames):
            vis = ep.visible[f]
            uv = np.round(ep.tracks[f][vis]).astype(int)
            u, v = np.clip(uv[:, 0], 0, 63), np.clip(uv[:, 1], 0, 63)
            z = transform_points(np.linalg.inv(ep.world_T_cam[f]), ep.track_points[f][vis].astype(np.float64))[:, 2]
            errors.append(np.abs(ep.depth[f, v, u] - z))
            owners = ep.track_owner[vis]
            expected = [names.index("gripper" if o in ("link/hand", "link/left_finger_link", "link/right_finger_link")
                                    else "arm" if o.startswith("link/") else o) for o in owners]
            same_id.append(ep.instance[f, v, u] == np.array(expected))
        errors, same_id = np.concatenate(errors), np.concatenate(same_id)
        # nearest-pixel sampling: exact inside surfaces, off at silhouettes
        assert np.median(errors) < 0.005, task
        assert np.mean(errors < 0.02) > 0.85, task
        assert same_id.mean() > 0.8, task


def test_occluded_points_are_behind_the_rendered_surface(episodes_by_task):
    ep = episodes_by_task["pick_up_block"]
    hidden_in_frame = []
    for f in range(ep.num_frames):
        cam = transform_points(np.linalg.inv(ep.world_T_cam[f]), ep.track_points[f].astype(np.float64))
        uv = ep.tracks[f]
        inside = (uv[:, 0] > 1) & (uv[:, 0] < 62) & (uv[:, 1] > 1) & (uv[:, 1] < 62) & ~ep.visible[f]
        u, v = np.round(uv[inside]).astype(int).T
        hidden_in_frame.append(ep.depth[f, v, u] < cam[inside, 2] - 0.003)
    hidden = np.concatenate(hidden_in_frame)
    assert len(hidden) > 20 and hidden.mean() > 0.8
