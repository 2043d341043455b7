"""What the AIDS views share (viz/aids_views.py): the gripper wireframe sits at the grasp, and lifted keypoints
are the depth back-projection."""

import numpy as np

from gem4d_lite.aids.grasp import FINGERTIP_BEYOND_EE
from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.viz.aids_views import gripper_wireframe, lift_keypoints
from gem4d_lite.world.robot_description import ArmDimensions


def test_gripper_wireframe_is_the_gripper_at_the_grasp():
    fingers = ArmDimensions()
    pose = np.eye(4)
    pose[:3, :3] = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # approach straight down
    pose[:3, 3] = [0.1, -0.05, 0.03]
    ends = gripper_wireframe(pose, 0.04).reshape(4, 2, 3)
    left, right, palm, stub = ends
    # fingers: parallel to the approach axis, one finger thickness wider than the contacts, tips past the center
    np.testing.assert_allclose(np.linalg.norm(left[0] - right[0]), 0.04 + fingers.finger_thickness)
    np.testing.assert_allclose(left[1] - left[0], fingers.finger_length * pose[:3, 2], atol=1e-12)
    np.testing.assert_allclose((left[1] + right[1]) / 2, pose[:3, 3] + FINGERTIP_BEYOND_EE * pose[:3, 2], atol=1e-12)
    np.testing.assert_allclose(palm, [left[0], right[0]])
    assert stub[1][2] > stub[0][2]  # the wrist goes up, away from the table, for a top-down grasp


def test_lift_keypoints_matches_the_depth_back_projection(episode):
    rng = np.random.default_rng(0)
    uv = rng.integers(0, 64, size=(20, 2)).astype(float)
    lifted = lift_keypoints(uv, episode.depth[3], episode.K, episode.world_T_cam[3])
    grid = depth_to_points(episode.depth[3], episode.K, episode.world_T_cam[3])
    np.testing.assert_allclose(lifted, grid[uv[:, 1].astype(int), uv[:, 0].astype(int)], atol=1e-9)
