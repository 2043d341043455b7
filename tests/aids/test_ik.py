"""Inverse kinematics of EE trajectories: convergence, retries, joint limits, unreachable poses reported."""

import numpy as np
import pytest

from gem4d_lite.aids.config import IKConfig
from gem4d_lite.aids.ik import trajectory_to_joints
from gem4d_lite.geometry.se3 import geodesic_distance
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.expert import IK_SEEDS


def _within_limits(arm, joints):
    return bool(np.all(joints >= arm.joint_limits[:, 0] - 1e-9) and np.all(joints <= arm.joint_limits[:, 1] + 1e-9))


def test_feasible_trajectory_converges(episodes_by_task):
    arm = default_arm()
    for task, ep in episodes_by_task.items():
        result = trajectory_to_joints(ep.world_T_ee, arm, start_joints=ep.joints[0])
        assert result.all_converged and result.unreachable_frames == [], task
        assert result.err_pos.max() < 1.5e-3 and result.err_rot.max() < 1e-2, task
        reached = arm.ee_pose(result.joints)  # errors are re-measured by forward kinematics
        assert np.abs(reached[:, :3, 3] - ep.world_T_ee[:, :3, 3]).max() < 1.5e-3
        assert geodesic_distance(reached[:, :3, :3], ep.world_T_ee[:, :3, :3]).max() < 1e-2
        assert _within_limits(arm, result.joints)
        # continuing from the episode's start, the path stays on the expert's branch: no jumps
        assert result.max_step.max() < 1.0, task


def test_unreachable_middle_frame_is_reported_and_the_others_converge(episodes_by_task):
    arm = default_arm()
    goals = episodes_by_task["pick_up_block"].world_T_ee.copy()
    middle = len(goals) // 2
    goals[middle, :3, 3] = [1.5, 0.0, 0.3]  # 1.2 m from the base: beyond the arm's reach (~0.7 m)
    result = trajectory_to_joints(goals, arm)
    assert result.unreachable_frames == [middle]
    assert not result.converged[middle] and result.err_pos[middle] > 0.5
    others = np.arange(len(goals)) != middle
    assert result.converged[others].all() and result.err_pos[others].max() < 1.5e-3
    assert np.all(np.isfinite(result.joints)) and _within_limits(arm, result.joints)


def test_retries_reach_poses_the_elbow_up_seeds_miss():
    """Poses made by forward kinematics of random configurations are reachable by construction."""
    arm = default_arm()
    rng = np.random.default_rng(0)
    low, high = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    goals = arm.ee_pose(low + rng.random((40, 6)) * (high - low))
    goals = goals[goals[:, 2, 3] > 0.02]  # above the table
    plain = arm.solve_ik_path(goals, IK_SEEDS, pos_tolerance=IKConfig().pos_tolerance)
    assert not plain.all_converged  # the elbow-up seeds alone miss some of them
    result = trajectory_to_joints(goals, arm)
    assert result.all_converged, result.unreachable_frames
    assert result.err_pos.max() < 1.5e-3
    assert _within_limits(arm, result.joints)


def test_joint_limits_hold_for_goals_at_the_edge_of_the_workspace():
    arm = default_arm()
    rng = np.random.default_rng(1)
    low, high = arm.joint_limits[:, 0], arm.joint_limits[:, 1]
    q = low + rng.random((12, 6)) * (high - low)
    q[:, 1] = high[1]  # shoulder at its limit
    goals = arm.ee_pose(q)
    goals[::3, :3, 3] *= 1.6  # and some pushed out of reach
    result = trajectory_to_joints(goals, arm, seed=3)
    assert _within_limits(arm, result.joints)
    assert set(result.unreachable_frames) == set(np.nonzero(~result.converged)[0].tolist())
    assert np.all(result.err_pos[result.converged] < 1.5e-3)


def test_same_seed_same_joints_and_bad_input_raises(episodes_by_task):
    goals = episodes_by_task["reach_target"].world_T_ee.copy()
    goals[3, :3, 3] = [1.5, 0.0, 0.3]
    a, b = trajectory_to_joints(goals, seed=5), trajectory_to_joints(goals, seed=5)
    assert np.array_equal(a.joints, b.joints)
    with pytest.raises(ValueError, match=r"\(T, 4, 4\)"):
        trajectory_to_joints(np.eye(4))
    goals[2, 0, 3] = np.nan
    with pytest.raises(ValueError, match="frames \\[2\\]"):
        trajectory_to_joints(goals)
