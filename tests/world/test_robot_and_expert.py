"""The toy arm (URDF, CAD mesh, FK/IK) and the scripted expert."""

import numpy as np
import pytest
import trimesh

from gem4d_lite.paths import robot_dir
from gem4d_lite.world.arm import ToyArm, default_arm
from gem4d_lite.world.expert import IK_SEEDS
from gem4d_lite.world.expert_stats import measure_expert
from gem4d_lite.world.robot_description import urdf_text
from gem4d_lite.world.tasks import TASKS, top_down


def test_shipped_urdf_is_the_generated_one():
    assert (robot_dir() / "toy_arm.urdf").read_text() == urdf_text()


def test_shipped_cad_mesh_matches_the_gripper_links():
    shipped = trimesh.load(robot_dir() / "ee_gripper.stl")
    built = default_arm().gripper_cad_mesh()
    assert np.allclose(np.sort(shipped.vertices, 0), np.sort(built.vertices, 0), atol=1e-5)
    # the grasp center (EE origin) lies between the fingers, below the palm along z
    assert abs(built.bounds.mean(0)[1]) < 1e-6 and built.bounds[0, 2] < 0 < built.bounds[1, 2]


def test_ik_reaches_goals_across_the_workspace():
    arm = default_arm()
    goals = np.stack([top_down([x, y, 0.03], yaw) for x in (-0.18, 0.0, 0.18) for y in (-0.1, 0.14)
                      for yaw in (-0.7, 0.0, 0.7)])
    result = arm.solve_ik(goals, IK_SEEDS)
    assert result.converged.all()
    reached = arm.ee_pose(result.joints)
    assert np.abs(reached[:, :3, 3] - goals[:, :3, 3]).max() < 1.5e-3
    assert np.all(result.joints >= arm.joint_limits[:, 0] - 1e-9) and np.all(result.joints <= arm.joint_limits[:, 1] + 1e-9)


def test_unreachable_goal_is_reported_not_hidden():
    result = default_arm().solve_ik(top_down([0.0, -1.5, 0.03])[None], IK_SEEDS)
    assert not result.converged[0] and result.err_pos[0] > 0.1


def test_ik_rejects_nan_goal():
    goal = top_down([0.0, 0.0, 0.03])
    goal[0, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        default_arm().solve_ik(goal[None], IK_SEEDS)


def test_missing_urdf_names_the_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing.urdf"):
        ToyArm(tmp_path / "nothing.urdf")


@pytest.mark.slow
def test_expert_succeeds_on_nearly_all_plannable_layouts():
    # the full 200-seed measurement is `gem4d-lite expert-stats`; here 12 seeds per task
    for task in TASKS:
        stats = measure_expert(task, range(1000, 1012))
        done = stats.counts.get("succeeded", 0) + stats.counts.get("failed", 0)
        assert done >= 8, (task, stats.counts)
        assert stats.execution_success_rate >= 0.9, (task, stats.counts)
