"""Reach and push insertions: the EE height the estimated depth gets wrong, replaced where the task fixes it."""

import numpy as np

from gem4d_lite.aids.trajectory import insert_push, insert_reach
from gem4d_lite.world.tasks import top_down


def _path(xyz):
    return np.stack([top_down(p, yaw=0.1 * i) for i, p in enumerate(xyz)])


def test_reach_moves_the_last_near_frame_above_the_target():
    target = np.array([0.10, 0.05, 0.004])
    path = _path([[0.3, 0.0, 0.25], [0.12, 0.05, 0.12], [0.11, 0.06, 0.08], [0.13, 0.07, 0.065]])
    out, k = insert_reach(path, target, 0.035, 0.05)
    assert k == 3  # the last frame within 5 cm, not the closest one (frame 2)
    np.testing.assert_allclose(out[3, :3, 3], [0.10, 0.05, 0.035])
    np.testing.assert_allclose(out[3, :3, :3], path[3, :3, :3])
    np.testing.assert_allclose(out[:3], path[:3])


def test_reach_far_from_the_target_is_left_alone():
    path = _path([[0.3, 0.0, 0.25], [0.25, 0.0, 0.1]])
    out, k = insert_reach(path, np.array([0.0, 0.0, 0.0]), 0.035, 0.05)
    assert k == -1
    np.testing.assert_allclose(out, path)


def test_push_lowers_only_the_low_frames_after_the_start():
    path = _path([[0.3, 0.0, 0.05], [0.2, 0.0, 0.12], [0.15, 0.0, 0.055], [0.1, 0.0, 0.04], [0.1, 0.0, 0.11]])
    out, moved = insert_push(path, 0.02, 0.08)
    assert moved.tolist() == [2, 3]
    np.testing.assert_allclose(out[[2, 3], 2, 3], 0.02)
    np.testing.assert_allclose(out[[2, 3], :2, 3], path[[2, 3], :2, 3])
    np.testing.assert_allclose(out[[0, 1, 4]], path[[0, 1, 4]])
