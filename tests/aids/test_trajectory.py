"""Waypoints: symmetry unwrapping, grasp insertion, gripper commands, smoothing."""

import numpy as np
import pytest

from gem4d_lite.aids.trajectory import (CLOSED, OPEN, build_waypoints, closest_frame, half_turn, smooth,
                                        unwrap_symmetry)
from gem4d_lite.geometry.se3 import geodesic_distance
from gem4d_lite.world.tasks import top_down


def _line(num=6):
    return np.stack([top_down([0.02 * t, 0.0, 0.2 - 0.03 * t], 0.1 * t) for t in range(num)])


def test_unwrap_removes_half_turn_flips():
    poses = _line()
    flipped = poses.copy()
    flipped[2], flipped[4] = half_turn(poses[2]), half_turn(poses[4])
    assert geodesic_distance(flipped[2][:3, :3], poses[2][:3, :3]) == pytest.approx(np.pi)
    assert np.allclose(unwrap_symmetry(flipped), poses)


def test_grasp_is_inserted_with_a_pre_grasp_and_closes_in_place():
    poses = _line()
    grasp = top_down([0.05, 0.01, 0.03], 0.2)
    k = closest_frame(poses, grasp[:3, 3])
    wp = build_waypoints("pick_up_block", poses, grasp, k)
    i = wp.labels.index("grasp")
    assert wp.labels[i - 1] == "pre-grasp" and wp.labels[i + 1] == "grasp (close)"
    assert wp.world_T_ee[i - 1][2, 3] == pytest.approx(0.03 + 0.08)  # above G along the approach axis
    assert np.array_equal(wp.world_T_ee[i], wp.world_T_ee[i + 1])
    assert np.all(wp.gripper[: i + 1] == OPEN) and np.all(wp.gripper[i + 1:] == CLOSED)
    assert len(wp.world_T_ee) == len(poses) + 2


def test_put_opens_above_the_place_point():
    poses = _line(8)
    grasp = poses[2].copy()
    bin_point = np.array([0.12, 0.0, 0.0])
    wp = build_waypoints("put_block_in_bin", poses, grasp, 2, place_point=bin_point)
    release = int(np.nonzero(np.diff(wp.gripper) > 0)[0][0]) + 1
    assert "release" in wp.labels[release]
    assert abs(wp.world_T_ee[release][0, 3] - 0.12) < 0.011
    assert np.array_equal(wp.world_T_ee[release], wp.world_T_ee[release - 1])  # opens in place
    dense = smooth(wp, 2)
    opening = int(np.nonzero(np.diff(dense.gripper) > 0)[0][0]) + 1
    assert np.allclose(dense.world_T_ee[opening], wp.world_T_ee[release])  # not on the way there


def test_put_refuses_a_grasp_in_the_last_frame_with_a_clear_error():
    """A generated video that reaches the block only at its end leaves nothing to carry it to the bin."""
    poses = _line(8)
    with pytest.raises(ValueError, match="only in the last frame"):
        build_waypoints("put_block_in_bin", poses, poses[7].copy(), 7, place_point=np.array([0.12, 0.0, 0.0]))
    with pytest.raises(ValueError, match="no frame at or after 8"):
        closest_frame(poses, np.zeros(3), after=8)


def test_slide_and_reach_commands():
    poses = _line()
    assert np.all(build_waypoints("slide_block_to_target", poses).gripper[1:] == CLOSED)
    assert np.all(build_waypoints("reach_target", poses).gripper == OPEN)
    with pytest.raises(ValueError, match="needs a grasp"):
        build_waypoints("pick_up_block", poses)


def test_smoothing_interpolates_on_the_segments():
    wp = build_waypoints("reach_target", _line())
    dense = smooth(wp, 3)
    assert len(dense.world_T_ee) == 1 + 3 * (len(wp.world_T_ee) - 1)
    assert np.allclose(dense.world_T_ee[::3], wp.world_T_ee)
    mid = dense.world_T_ee[1][:3, 3]
    assert np.allclose(mid, wp.world_T_ee[0][:3, 3] + (wp.world_T_ee[1][:3, 3] - wp.world_T_ee[0][:3, 3]) / 3)
