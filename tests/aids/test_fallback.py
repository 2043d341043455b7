"""Geometry-kinematics fallback: which poses are rejected and how they are filled."""

import numpy as np
import pytest

from gem4d_lite.aids.config import PoseConfig
from gem4d_lite.aids.fallback import FramePose, recover_trajectory
from gem4d_lite.geometry.se3 import geodesic_distance, make_pose, rotation_z


def _track(num=5):
    """EE moving 2 cm per frame along x, yawing 0.1 rad per frame; centroid 3 cm above the EE."""
    poses = [make_pose(rotation_z(0.1 * t), [0.02 * t, 0.0, 0.1]) for t in range(num)]
    return [FramePose(p, 0.9, p[:3, 3] + [0, 0, 0.03]) for p in poses], poses


def test_confident_poses_pass_untouched():
    est, truth = _track()
    out = recover_trajectory(est, PoseConfig())
    assert out.accepted.all() and np.allclose(out.world_T_ee, np.stack(truth))


def test_low_confidence_jump_is_rejected_and_filled_from_geometry():
    est, truth = _track()
    bad = make_pose(rotation_z(2.0), [0.3, 0.2, 0.1])
    est[2] = FramePose(bad, 0.7, truth[2][:3, 3] + [0, 0, 0.03])
    out = recover_trajectory(est, PoseConfig(eps_t=0.06))
    assert not out.accepted[2] and out.source[2] == "fallback" and "jump" in out.reasons[2]
    assert np.allclose(out.world_T_ee[2][:3, 3], truth[2][:3, 3])  # centroid + offset
    assert geodesic_distance(out.world_T_ee[2][:3, :3], truth[2][:3, :3]) < 1e-9  # slerp of neighbors


def test_a_fit_below_the_kappa_floor_is_rejected_even_without_a_jump():
    est, truth = _track()
    est[3] = FramePose(truth[3], 0.3, truth[3][:3, 3] + [0, 0, 0.03])
    out = recover_trajectory(est, PoseConfig(kappa_floor=0.5))
    assert not out.accepted[3] and "floor" in out.reasons[3]


def test_low_confidence_without_a_jump_is_kept():
    est, truth = _track()
    est[3] = FramePose(truth[3], 0.6, truth[3][:3, 3] + [0, 0, 0.03])
    assert recover_trajectory(est, PoseConfig()).accepted[3]


def test_confident_jump_is_kept_only_with_high_kappa():
    est, _ = _track()
    est[2] = FramePose(make_pose(rotation_z(2.0), [0.3, 0.2, 0.1]), 0.95, None)
    assert recover_trajectory(est, PoseConfig(kappa_star=0.6)).accepted[2]
    assert not recover_trajectory(est, PoseConfig(kappa_star=0.99)).accepted[2]


def test_missing_pose_and_mask_interpolates_between_neighbors():
    est, truth = _track()
    est[2] = FramePose(None, 0.0, None)
    out = recover_trajectory(est, PoseConfig())
    assert np.allclose(out.world_T_ee[2], truth[2])


def test_ablation_uses_raw_poses_and_holds_missing_ones():
    est, truth = _track()
    bad = make_pose(rotation_z(2.0), [0.3, 0.2, 0.1])
    est[2] = FramePose(bad, 0.2, None)
    est[3] = FramePose(None, 0.0, None)
    out = recover_trajectory(est, PoseConfig(fallback=False))
    assert np.allclose(out.world_T_ee[2], bad) and np.allclose(out.world_T_ee[3], bad) and out.source[3] == "held"


def test_failed_initial_registration_is_an_error():
    est, _ = _track()
    est[0] = FramePose(None, 0.0, None)
    with pytest.raises(ValueError, match="frame 0"):
        recover_trajectory(est, PoseConfig())


def test_a_mask_centroid_far_from_the_neighbors_is_not_trusted():
    est, truth = _track()
    bad = make_pose(rotation_z(2.0), [0.3, 0.2, 0.1])
    est[2] = FramePose(bad, 0.2, np.array([0.5, -0.4, 0.3]))  # a mask found in a collapsed frame
    out = recover_trajectory(est, PoseConfig(centroid_tolerance=0.1))
    assert np.allclose(out.world_T_ee[2][:3, 3], truth[2][:3, 3])  # interpolated between frames 1 and 3
