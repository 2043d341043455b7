"""Known-shape fits to masks (blocks, target disks), block/disk classification, and grasps on a noisy cloud."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from gem4d_lite.aids.config import AIDSConfig, GraspConfig, ShapeConfig
from gem4d_lite.aids.grasp import best_grasp, sample_antipodal_grasps
from gem4d_lite.aids.segmentation import color_mask, ee_mask
from gem4d_lite.aids.shape_fit import block_cloud, fit_shape, ray_on_plane
from gem4d_lite.aids.shape_segmentation import classify_component
from gem4d_lite.eval.aids_evaluate import run_on_episode
from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.world import assets
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import top_down

S = assets.BLOCK_SIZE


@pytest.fixture(scope="module")
def pick():
    return make_episode("pick_up_block", 11)


@pytest.fixture(scope="module")
def slide():
    return make_episode("slide_block_to_target", 12)


def _object_mask(ep, name, frame=0):
    """The rendered object's pixels that its color segments (what AIDS's grounding sees)."""
    return (ep.instance[frame] == ep.instance_names.index(name)) & color_mask(ep.rgb[frame], name.split("_")[0])


def _yaw_error(a, b):
    d = abs(a - b) % (np.pi / 2)
    return min(d, np.pi / 2 - d)


def test_block_fit_recovers_the_true_pose_without_depth(pick):
    name = pick.task_objects["block"]
    fit = fit_shape("block", _object_mask(pick, name), pick.K, pick.world_T_cam[0], ignore=ee_mask(pick.rgb[0]))
    pose = pick.object_poses[name][0]
    assert np.linalg.norm(fit.center - pose[:2, 3]) < 0.004
    assert _yaw_error(fit.yaw, np.arctan2(pose[1, 0], pose[0, 0])) < np.radians(8)
    assert fit.mismatch < 0.3


def test_disk_fit_and_block_vs_disk_classification(slide):
    target, block = slide.task_objects["target"], slide.task_objects["block"]
    kind, fit = classify_component(_object_mask(slide, target), slide.K, slide.world_T_cam[0], ShapeConfig())
    assert kind == "target"
    assert np.linalg.norm(fit.center - slide.object_poses[target][0][:2, 3]) < 0.005
    kind, _ = classify_component(_object_mask(slide, block), slide.K, slide.world_T_cam[0], ShapeConfig())
    assert kind == "block"


def test_block_fit_holds_on_a_ragged_mask(pick):
    """Edge pixels flipped at random (a noisier segmentation): still within 6 mm."""
    name = pick.task_objects["block"]
    mask = _object_mask(pick, name)
    rng = np.random.default_rng(0)
    edge = mask ^ np.roll(mask, 1, 0) | mask ^ np.roll(mask, 1, 1)
    flip = edge & (rng.random(mask.shape) < 0.3)
    fit = fit_shape("block", mask ^ flip, pick.K, pick.world_T_cam[0])
    assert np.linalg.norm(fit.center - pick.object_poses[name][0][:2, 3]) < 0.006


def test_ray_on_plane_hits_the_plane_under_the_pixel(pick):
    uv = np.array([30.0, 40.0])
    xy = ray_on_plane(uv, 0.0, pick.K, pick.world_T_cam[0])
    point = depth_to_points(pick.depth[0], pick.K, pick.world_T_cam[0])[40, 30]
    if abs(point[2]) < 1e-3:  # that pixel shows the table
        assert np.linalg.norm(xy - point[:2]) < 1e-3


def test_model_cloud_grasp_closes_across_faces_where_the_noisy_cloud_does_not_fit(pick):
    """A cube at yaw 30 deg: the model cloud's grasps close along a face normal with width ~S, centered on the
    block; the same block's cloud smeared along the camera rays (as on estimated depth) does not fit the jaws."""
    from gem4d_lite.aids.shape_fit import ShapeFit

    fit = ShapeFit("block", 0.1, -0.05, np.radians(30), 0.1)
    points, normals = block_cloud(fit)
    assert np.allclose(points[:, 2].max(), S) and np.allclose(np.abs(points[:, :2] - [0.1, -0.05]).max(), S / 2 * (
        np.cos(np.radians(30)) + np.sin(np.radians(30))), atol=0.003)
    config = GraspConfig(complete_symmetry=False)
    grasps = sample_antipodal_grasps(points, config, np.random.default_rng(0), normals=normals)
    assert not grasps.is_empty
    assert np.all(np.abs(grasps.widths - S) < 0.006)
    closing = grasps.poses[:, :3, 1]
    faces = np.array([[np.cos(np.radians(30)), np.sin(np.radians(30)), 0], [-np.sin(np.radians(30)), np.cos(np.radians(30)), 0]])
    alignment = np.abs(closing @ faces.T).max(1)  # cos of the angle to the nearest face normal
    assert np.all(alignment > np.cos(np.arctan(config.friction) + 0.02))
    assert np.median(alignment) > np.cos(np.radians(10))
    reference = top_down([0.1, -0.05, S / 2])  # the video's EE at the grasp frame, here exactly above the block
    best = best_grasp(grasps, reference, config)
    assert np.linalg.norm(best.pose[:2, 3] - [0.1, -0.05]) < 0.008  # the sampler is discrete: ~5 mm
    rng = np.random.default_rng(1)
    eye = pick.world_T_cam[0][:3, 3]
    rays = (points - eye) / np.linalg.norm(points - eye, axis=1, keepdims=True)
    smeared = points + rays * rng.normal(0, 0.015, (len(points), 1))
    noisy = sample_antipodal_grasps(smeared, GraspConfig(), np.random.default_rng(0), viewpoint=eye)
    assert noisy.is_empty


def _smoothed_depth(ep):
    """A stand-in for the estimator's depth: the true depth blurred across object edges (1 px)."""
    return lambda frames: np.stack([gaussian_filter(d, 1.0) for d in ep.depth]).astype(np.float32)


@pytest.mark.parametrize("task,seed", [("pick_up_block", 11), ("put_block_in_bin", 6)])
def test_grasp_tasks_succeed_on_smoothed_depth_with_shapes_and_fail_without(task, seed):
    ep = make_episode(task, seed)
    config = AIDSConfig(depth_source="estimator")
    with_shapes = run_on_episode(ep, config, depth_fn=_smoothed_depth(ep))
    without = run_on_episode(ep, config.with_(shape={"enabled": False}), depth_fn=_smoothed_depth(ep))
    assert with_shapes.success, with_shapes.reason
    assert not without.success


def test_centered_keeps_the_grasps_near_the_block_center_and_all_when_none_is():
    from gem4d_lite.aids.grasp import GraspCandidates, centered

    poses = np.stack([top_down([0.1 + dx, 0.0, 0.025]) for dx in (0.0, 0.005, 0.02)])
    candidates = GraspCandidates(poses, np.full(3, S), np.ones(3), np.zeros((3, 2, 3)))
    kept = centered(candidates, np.array([0.1, 0.0, 0.025]), 0.01)
    assert len(kept) == 2 and np.allclose(kept.poses[:, 0, 3], [0.1, 0.105])
    assert len(centered(candidates, np.array([0.5, 0.0, 0.0]), 0.01)) == 3
