"""Antipodal grasp sampling and ranking (the GraspGen stand-in), down to a grasp executed in the simulator."""

import numpy as np
import pytest

from gem4d_lite.aids.config import GraspConfig
from gem4d_lite.aids.grasp import (GraspCandidates, best_grasp, complete_by_symmetry, estimate_normals, rank_grasps,
                                   sample_antipodal_grasps, top_face_center)
from gem4d_lite.aids.ik import trajectory_to_joints
from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.geometry.se3 import geodesic_distance, invert_pose
from gem4d_lite.world import assets
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.expert import IK_SEEDS
from gem4d_lite.world.simulator import GRASP_TOLERANCE_XZ, Simulator
from gem4d_lite.world.tasks import OPEN, top_down

S = assets.BLOCK_SIZE
MU_ANGLE = np.arctan(GraspConfig().friction)


def _cube_cloud(center_xy=(0.1, -0.05), spacing=0.005):
    """Points (N, 3) and exact outward normals on the five faces of a cube standing on the table (no bottom)."""
    g = np.arange(-S / 2 + spacing / 2, S / 2, spacing)
    a, b = [x.ravel() for x in np.meshgrid(g, g)]
    points, normals = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            if axis == 2 and sign < 0:
                continue  # the bottom face rests on the table
            p = np.zeros((len(a), 3))
            others = [i for i in range(3) if i != axis]
            p[:, others[0]], p[:, others[1]], p[:, axis] = a, b, sign * S / 2
            n = np.zeros_like(p)
            n[:, axis] = sign
            points.append(p)
            normals.append(n)
    points = np.concatenate(points) + [center_xy[0], center_xy[1], S / 2]
    return points, np.concatenate(normals)


def _block_cloud(ep, frame=0):
    """The target block's pixels lifted with the true depth: a single-view cloud (world, m)."""
    name = ep.task_objects["block"]
    mask = ep.instance[frame] == ep.instance_names.index(name)
    points = depth_to_points(ep.depth[frame], ep.K, ep.world_T_cam[frame])[mask]
    center = ep.object_poses[name][frame] @ np.array([0, 0, S / 2, 1.0])
    return points, center[:3], name


def _reference(ep, center):
    """The paper's reference: the EE pose of the trajectory closest to the target."""
    return ep.world_T_ee[np.argmin(np.linalg.norm(ep.world_T_ee[:, :3, 3] - center, axis=1))]


@pytest.fixture(scope="module")
def block_episodes():
    return [make_episode(task, seed) for task, seed in
            [("pick_up_block", 0), ("pick_up_block", 1), ("put_block_in_bin", 2), ("put_block_in_bin", 5)]]


# ----------------------------------------------------------------------------- synthetic clouds


@pytest.mark.parametrize("estimated_normals", [False, True])
def test_full_cube_cloud_gives_antipodal_grasps_of_the_cube_width(estimated_normals):
    points, normals = _cube_cloud()
    config = GraspConfig(complete_symmetry=False)
    if estimated_normals:
        normals = estimate_normals(points, config.normal_neighbors)  # oriented away from the centroid
    grasps = sample_antipodal_grasps(points, config, np.random.default_rng(0), normals=normals)
    assert len(grasps) > 100
    # contacts on opposite side faces, the line between them inside the friction cone of both
    center = np.array([0.1, -0.05, S / 2])
    local = grasps.contacts - center
    axis = np.abs(local[:, 0] - local[:, 1]).argmax(1)
    rows = np.arange(len(axis))
    assert np.all(axis < 2)  # side faces (a vertical closing line would need an upward approach)
    # (contacts are the surface points' projections onto the sampled line: on the faces within ~2 mm)
    assert np.allclose(np.abs(local[rows, :, axis]), S / 2, atol=0.0025)
    assert np.all(np.sign(local[rows, 0, axis]) == -np.sign(local[rows, 1, axis]))
    line = (grasps.contacts[:, 1] - grasps.contacts[:, 0]) / grasps.widths[:, None]
    assert np.degrees(np.arccos(np.abs(line[rows, axis]))).max() <= np.degrees(MU_ANGLE) + 1e-6
    # widths ~ the cube side: >= S, and no more than the chord of a line tilted inside the cone
    assert grasps.widths.min() >= S - 1e-9 and grasps.widths.max() < S / np.cos(MU_ANGLE)
    assert np.median(grasps.widths) < S + 0.003
    assert np.abs(grasps.poses[:, :3, 3] - center).max() < S / 2 + 0.0025  # inside (start points jitter 2.5 mm)
    # the EE frame convention: y = closing axis along the contacts, z = approach, from above
    assert np.allclose(grasps.poses[:, :3, 1], line)
    assert np.all(grasps.poses[:, 2, 2] < GraspConfig().max_approach_z)
    assert np.all(grasps.poses[:, 2, 3] > GraspConfig().min_center_height)
    assert np.allclose(np.linalg.det(grasps.poses[:, :3, :3]), 1.0)


def test_flat_cloud_yields_no_grasp():
    g = np.arange(-0.06, 0.06, 0.006)
    x, y = [v.ravel() for v in np.meshgrid(g, g)]
    table = np.stack([x, y, np.zeros_like(x)], 1)
    grasps = sample_antipodal_grasps(table, GraspConfig(), np.random.default_rng(0))
    assert grasps.is_empty and "no antipodal grasp found" in grasps.message
    assert best_grasp(grasps, top_down([0, 0, 0.02]), GraspConfig()) is None


def test_table_pixels_of_an_episode_yield_no_grasp(block_episodes):
    ep = block_episodes[0]
    points = depth_to_points(ep.depth[0], ep.K, ep.world_T_cam[0])[ep.instance[0] == 1]
    patch = points[np.linalg.norm(points[:, :2] - points[:, :2].mean(0), axis=1) < 0.08]
    assert len(patch) > 30
    grasps = sample_antipodal_grasps(patch, GraspConfig(), np.random.default_rng(0),
                                     viewpoint=ep.world_T_cam[0][:3, 3])
    assert grasps.is_empty


def test_too_few_points_is_an_explicit_empty_result_and_bad_input_raises():
    grasps = sample_antipodal_grasps(np.zeros((3, 3)), GraspConfig(), np.random.default_rng(0))
    assert grasps.is_empty and "3 points" in grasps.message
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        sample_antipodal_grasps(np.zeros((10, 2)), GraspConfig(), np.random.default_rng(0))
    points = np.random.default_rng(0).random((20, 3))
    points[3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        sample_antipodal_grasps(points, GraspConfig(), np.random.default_rng(0))


# ----------------------------------------------------------------------------- ranking


def test_ranking_prefers_the_candidate_closest_to_the_reference_with_the_half_turn_symmetry():
    c = np.array([0.1, 0.0, 0.025])
    poses = np.stack([
        top_down(c + [0.03, 0, 0], yaw=0.0),  # 3 cm off, same rotation: cost 0.03
        top_down(c + [0.005, 0, 0], yaw=np.pi),  # 5 mm off, the same grasp half-turned: cost 0.005
        top_down(c, yaw=np.pi / 2),  # on target, a quarter turn off: cost 0.05 * pi / 2 = 0.0785
    ])
    candidates = GraspCandidates(poses, np.full(3, S), np.ones(3), np.zeros((3, 2, 3)))
    config = GraspConfig()
    order, costs = rank_grasps(candidates, top_down(c), config)
    assert order.tolist() == [1, 0, 2]
    assert costs == pytest.approx([0.03, 0.005, config.lambda_R * np.pi / 2], abs=1e-9)
    best = best_grasp(candidates, top_down(c), config)
    assert best.index == 1 and best.cost == pytest.approx(0.005)
    # returned half-turned, so its rotation matches the reference's (one of the two equivalent ones)
    assert geodesic_distance(best.pose[:3, :3], top_down(c)[:3, :3]) < 1e-9
    assert np.allclose(best.pose[:3, 3], c + [0.005, 0, 0])
    # translation only (lambda_R = 0): the on-target quarter turn wins
    assert rank_grasps(candidates, top_down(c), GraspConfig(lambda_R=0.0))[0][0] == 2


# ----------------------------------------------------------------------------- single views of episode blocks


def test_symmetry_completion_puts_the_missing_side_on_the_block(block_episodes):
    for ep in block_episodes:
        points, center, name = _block_cloud(ep)
        pose = ep.object_poses[name][0]
        assert np.linalg.norm(top_face_center(points) - center[:2]) < 0.004
        normals = estimate_normals(points, 8, viewpoint=ep.world_T_cam[0][:3, 3])
        full, full_normals = complete_by_symmetry(points, normals)
        local = (full - pose[:3, 3]) @ pose[:3, :3] - [0, 0, S / 2]  # block-centered coordinates
        # every completed point lies on the cube's surface (within the axis error, a few mm)
        surface_distance = np.abs(np.abs(local).max(1) - S / 2)
        assert surface_distance.max() < 0.006
        # and the far side is now covered: points on both faces of each horizontal axis
        for axis in (0, 1):
            assert np.any(local[:, axis] > S / 2 - 0.006) and np.any(local[:, axis] < -S / 2 + 0.006)


def test_single_view_block_needs_the_completion(block_episodes):
    """Without the far side no antipodal pair exists: the single view shows at most two adjacent side faces."""
    for ep in block_episodes:
        points, _, _ = _block_cloud(ep)
        viewpoint = ep.world_T_cam[0][:3, 3]
        partial = sample_antipodal_grasps(points, GraspConfig(complete_symmetry=False), np.random.default_rng(0),
                                          viewpoint=viewpoint)
        completed = sample_antipodal_grasps(points, GraspConfig(), np.random.default_rng(0), viewpoint=viewpoint)
        assert len(partial) <= 0.1 * len(completed), (len(partial), len(completed))
        assert len(completed) >= 40


def test_best_grasp_on_real_single_views_lies_within_the_simulator_tolerance(block_episodes):
    config = GraspConfig()
    for ep in block_episodes:
        points, center, name = _block_cloud(ep)
        assert 20 <= len(points) <= 80
        grasps = sample_antipodal_grasps(points, config, np.random.default_rng(ep.seed),
                                         viewpoint=ep.world_T_cam[0][:3, 3])
        best = best_grasp(grasps, _reference(ep, center), config)
        assert best is not None
        local = invert_pose(best.pose) @ np.append(center, 1.0)  # block center in the EE frame
        # measured over 60 episodes: median 6 mm, max 12.6 mm (13.2 mm on one of these since the camera
        # orbit became the same in every episode); |y| (the closing axis) <= 3.7 mm
        assert np.linalg.norm(local[:3]) < 0.014
        assert abs(local[0]) < GRASP_TOLERANCE_XZ[0] and abs(local[2]) < GRASP_TOLERANCE_XZ[1]
        assert abs(local[1]) < 0.004
        # the antipodal width in the symmetry-completed cloud: 4.70-5.72 cm over 40 block episodes of the current
        # camera (pick and put, seeds 0-19): the completed far side sits a few mm off
        assert S - 3.5e-3 < best.width < S / np.cos(MU_ANGLE)
        assert best.pose[2, 2] < -0.9  # the reference comes from above: so does the grasp


def test_best_grasp_executes_in_the_simulator(block_episodes):
    """Home posture -> 10 cm above the grasp along its approach -> the grasp -> close -> lift: the block is held."""
    arm = default_arm()
    config = GraspConfig()
    for ep in block_episodes:
        points, center, name = _block_cloud(ep)
        grasps = sample_antipodal_grasps(points, config, np.random.default_rng(ep.seed),
                                         viewpoint=ep.world_T_cam[0][:3, 3])
        grasp = best_grasp(grasps, _reference(ep, center), config).pose
        above = grasp.copy()
        above[:3, 3] -= 0.10 * grasp[:3, 2]
        plan = trajectory_to_joints(np.stack([above, grasp]), arm, start_joints=IK_SEEDS[0])
        assert plan.all_converged, plan.unreachable_frames
        sim = Simulator(ep.layout(), arm)
        sim.reset(IK_SEEDS[0], OPEN)
        sim.step(plan.joints[0], OPEN)
        sim.step(plan.joints[1], OPEN)
        state = sim.step(plan.joints[1], 0.0)
        assert state.held == name, (ep.task, ep.seed, state.events)
        # the fingers stop at the block's extent along the closing axis: S when aligned with a face, more across a
        # diagonal (5.25-7.25 cm over 40 block episodes of the current camera, every block held), never fully open
        assert S - 1e-6 <= state.gripper < config.max_width
        state = sim.step(plan.joints[0], 0.0)
        assert state.held == name and state.object_poses[name][2, 3] > 0.05  # lifted with the EE
