"""Kinematic simulator: grasp and carry, push, release into the bin, replay of episodes."""

import numpy as np
import pytest

from gem4d_lite.geometry.se3 import make_pose, rotation_z
from gem4d_lite.world import assets
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import episode_success, replay
from gem4d_lite.world.expert import IK_SEEDS
from gem4d_lite.world.scene import Layout, SceneObject
from gem4d_lite.world.simulator import Simulator
from gem4d_lite.world.tasks import top_down


def _ik(poses):
    result = default_arm().solve_ik(np.stack(poses), IK_SEEDS)
    assert result.converged.all()
    return result.joints


def _layout(*objects):
    return Layout([SceneObject(n, k, c, make_pose(rotation_z(0.0), xyz)) for n, k, c, xyz in objects])


def test_grasp_carries_the_block_and_release_drops_it_in_the_bin():
    block_xy, bin_xy = np.array([0.05, 0.0]), np.array([-0.1, 0.05])
    layout = _layout(("red_block", "block", "red", [*block_xy, 0]), ("bin", "bin", "bin", [*bin_xy, 0]))
    center = np.array([*block_xy, assets.BLOCK_SIZE / 2])
    q = _ik([top_down(center + [0, 0, 0.1]), top_down(center), top_down(center + [0, 0, 0.12]),
             top_down([*bin_xy, 0.16])])
    sim = Simulator(layout, default_arm())
    sim.reset(q[0], 0.075)
    sim.step(q[1], 0.075)
    state = sim.step(q[1], 0.0)
    assert state.held == "red_block"
    assert state.gripper == pytest.approx(assets.BLOCK_SIZE, abs=1e-3)  # stopped by the block
    state = sim.step(q[2], 0.0)
    assert state.object_poses["red_block"][2, 3] == pytest.approx(0.12, abs=2e-3)  # lifted with the EE
    state = sim.step(q[3], 0.0)
    assert np.allclose(state.object_poses["red_block"][:2, 3], bin_xy, atol=2e-3)
    state = sim.step(q[3], 0.075)
    assert state.held is None
    assert state.object_poses["red_block"][2, 3] == pytest.approx(assets.support_height("bin"))
    assert state.events == ["grasp red_block", "release red_block"]


def test_closing_beside_a_block_grasps_nothing():
    layout = _layout(("red_block", "block", "red", [0.05, 0.0, 0]))
    q = _ik([top_down([0.12, 0.0, 0.025])])
    sim = Simulator(layout, default_arm())
    sim.reset(q[0], 0.075)
    state = sim.step(q[0], 0.0)
    assert state.held is None and state.gripper == 0.0
    assert np.array_equal(state.object_poses["red_block"], layout.objects[0].pose)


def test_closed_gripper_pushes_a_block_along_the_motion():
    layout = _layout(("red_block", "block", "red", [0.0, 0.0, 0]))
    q = _ik([top_down([-0.08, 0.0, 0.02]), top_down([0.06, 0.0, 0.02])])
    sim = Simulator(layout, default_arm(), substeps=16)
    sim.reset(q[0], 0.0)
    state = sim.step(q[1], 0.0)
    xy = state.object_poses["red_block"][:2, 3]
    reach = 0.014 + assets.BLOCK_SIZE / 2
    # the EE path between two joint targets is not quite straight: a few mm of sideways drift
    assert xy[0] == pytest.approx(0.06 + reach, abs=4e-3) and abs(xy[1]) < 1e-2


def test_bad_joint_input_is_refused():
    sim = Simulator(_layout(("red_block", "block", "red", [0, 0, 0])), default_arm())
    with pytest.raises(ValueError, match="6 finite"):
        sim.reset(np.array([0, 0, np.nan, 0, 0, 0]), 0.05)
    sim.reset(IK_SEEDS[0], 0.05)
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.full(6, np.nan), 0.05)


def test_replaying_an_episode_reproduces_its_objects_and_success(episodes_by_task):
    for task, ep in episodes_by_task.items():
        states = replay(ep)
        for name, poses in ep.object_poses.items():
            replayed = np.stack([s.object_poses[name] for s in states])
            assert np.abs(replayed - poses).max() < 1e-9, (task, name)
        assert np.abs(np.stack([s.world_T_ee for s in states]) - ep.world_T_ee).max() < 1e-9
        assert episode_success(ep, states[-1]), task
        assert not episode_success(ep, states[0]), f"{task} already succeeds at frame 0"


def test_replay_with_other_actions_fails(episodes_by_task):
    """Control: the success predicate is not trivially true — holding the start pose fails."""
    from copy import deepcopy

    for task, ep in episodes_by_task.items():
        frozen = deepcopy(ep)
        frozen.joints[:] = ep.joints[0]
        frozen.gripper[:] = ep.gripper[0]
        assert not episode_success(frozen, replay(frozen)[-1]), task
