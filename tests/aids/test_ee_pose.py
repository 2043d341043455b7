"""EE pose by CAD registration (the FoundationPose stand-in), against the episodes' true EE poses.

Measured when the bounds were set (64 episodes, seeds 0-15, 576 frames; true gripper pixels
lifted with true depth; one registration per frame, no init pose): translation error median
0.00 mm, 95th percentile 1.4 mm; rotation error median 0.00 deg, 95th percentile 0.01 deg; 0
frames beyond 1 cm or 15 deg (0 also without the camera view, and 0 when tracking from the
previous frame). kappa of a true gripper cloud 0.85-0.87, of a table patch 0.10-0.22, of
uniform noise 0.11-0.17. Time per registration ~17 ms (global search) and ~8 ms per frame when
tracking, on a busy 2-core CPU. Synthetic clouds at random poses and views: 47 of 48 within
2 mm / 2 deg (the miss saw only the hand box, which fits either way up).
"""

from __future__ import annotations


import numpy as np
import pytest
import trimesh

from gem4d_lite.aids.cad_model import sample_mesh_surface
from gem4d_lite.aids.config import PoseConfig
from gem4d_lite.aids.ee_pose import ee_pose_error, register_ee
from gem4d_lite.aids.free_space import CameraView
from gem4d_lite.aids.grounding import lift_mask
from gem4d_lite.aids.icp import batched_kabsch
from gem4d_lite.geometry.camera import look_at
from gem4d_lite.geometry.registration import kabsch
from gem4d_lite.geometry.se3 import make_pose, random_rotation, rotation_x, rotation_z
from gem4d_lite.tiny_data import sample_path
from gem4d_lite.world.arm import default_arm
from gem4d_lite.world.episode import load_episode
from gem4d_lite.world.tasks import TASKS

CONFIG = PoseConfig()
GRIPPER = 3  # instance id


@pytest.fixture(scope="module")
def episodes(episodes_by_task):
    """Two seeds per task: the shared seed-3 episodes and the shipped test-split samples."""
    return list(episodes_by_task.values()) + [load_episode(sample_path(task)) for task in TASKS]


def true_cloud(episode, frame: int) -> np.ndarray:
    return lift_mask(episode.instance[frame] == GRIPPER, episode.depth[frame], episode.K, episode.world_T_cam[frame])


def view_of(episode, frame: int) -> CameraView:
    return CameraView(episode.world_T_cam[frame], episode.depth[frame], episode.K)


def nearest_opening(opening: float) -> float:
    return min(CONFIG.openings, key=lambda o: abs(o - opening))


def _errors(estimates, truths) -> tuple[np.ndarray, np.ndarray]:
    errors = np.array([ee_pose_error(e, t) for e, t in zip(estimates, truths)])
    return errors[:, 0], np.degrees(errors[:, 1])


@pytest.mark.parametrize("with_view", [True, False])
def test_true_gripper_clouds_give_the_true_pose(episodes, with_view):
    estimates, truths, openings_right = [], [], []
    for ep in episodes:
        for f in range(ep.num_frames):
            est = register_ee(true_cloud(ep, f), CONFIG, view=view_of(ep, f) if with_view else None)
            assert est.ok and est.details["mode"] == "global"
            estimates.append(est)
            truths.append(ep.world_T_ee[f])
            openings_right.append(est.opening == nearest_opening(ep.gripper[f]))
    t_err, r_err = _errors(estimates, truths)
    assert np.median(t_err) < 0.002 and np.median(r_err) < 1.0
    assert np.mean((t_err < 0.01) & (r_err < 15.0)) >= 0.95, f"{np.sum((t_err >= 0.01) | (r_err >= 15))} misses"
    assert np.mean(openings_right) >= 0.9
    assert np.median([e.kappa for e in estimates]) > 0.8


def test_tracking_from_the_previous_pose(episodes):
    estimates, truths, modes = [], [], []
    for ep in episodes:
        previous = None
        for f in range(ep.num_frames):
            est = register_ee(true_cloud(ep, f), CONFIG, init_pose=previous, view=view_of(ep, f))
            previous = est.world_T_ee
            estimates.append(est)
            truths.append(ep.world_T_ee[f])
            modes.append(est.details["mode"])
    t_err, r_err = _errors(estimates, truths)
    assert np.mean((t_err < 0.01) & (r_err < 15.0)) >= 0.95
    assert modes.count("tracked") >= len(modes) // 2  # the EE moves up to ~25 cm between frames: not always


def test_kappa_is_higher_for_the_gripper_than_for_table_or_noise(episodes):
    rng = np.random.default_rng(0)
    for ep in episodes[::2]:
        gripper = ep.instance[0] == GRIPPER
        cloud = true_cloud(ep, 0)
        rows, cols = np.nonzero(gripper)
        table_rows, table_cols = np.nonzero(ep.instance[0] == 1)
        nearest = np.argsort((table_rows - rows.mean()) ** 2 + (table_cols - cols.mean()) ** 2)[: len(cloud)]
        patch = np.zeros_like(gripper)
        patch[table_rows[nearest], table_cols[nearest]] = True  # a table patch the size of the gripper
        noise = cloud.mean(axis=0) + rng.uniform(-0.05, 0.05, cloud.shape)
        k_gripper = register_ee(cloud, CONFIG).kappa
        k_table = register_ee(lift_mask(patch, ep.depth[0], ep.K, ep.world_T_cam[0]), CONFIG).kappa
        k_noise = register_ee(noise, CONFIG).kappa
        assert k_gripper > 0.8 and k_table < 0.4 and k_noise < 0.4, (k_gripper, k_table, k_noise)
        assert k_gripper > k_table + 0.4 and k_gripper > k_noise + 0.4


def test_synthetic_cloud_at_a_known_pose_is_recovered():
    """CAD surface points seen from a random direction, at random poses and openings."""
    arm, rng = default_arm(), np.random.default_rng(1)
    hits, errors = 0, []
    trials = 24
    for k in range(trials):
        opening = CONFIG.openings[k % 3]
        mesh = arm.gripper_cad_mesh(opening)
        truth = make_pose(random_rotation(rng), rng.uniform([-0.2, -0.2, 0.0], [0.2, 0.2, 0.4]))
        points, faces = trimesh.sample.sample_surface(mesh, 800, seed=int(rng.integers(2**30)))
        toward_camera = rng.normal(size=3)
        toward_camera /= np.linalg.norm(toward_camera)
        facing = (mesh.face_normals[faces] @ truth[:3, :3].T) @ toward_camera > 0.1
        cloud = (points[facing] @ truth[:3, :3].T + truth[:3, 3])[:120]
        up = np.array([0.0, 0.0, 1.0]) if abs(toward_camera[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        camera = look_at(truth[:3, 3] + 0.6 * toward_camera, truth[:3, 3], up)
        est = register_ee(cloud, CONFIG, view=CameraView(camera))
        t_err, r_err = ee_pose_error(est, truth)
        errors.append(t_err)
        hits += t_err < 0.002 and r_err < np.radians(2.0) and est.opening == opening
    assert hits >= trials - 2, f"{trials - hits} of {trials} missed"
    assert np.median(errors) < 1e-4


def test_too_few_points_gives_a_flagged_zero_kappa_estimate(episodes):
    cloud = true_cloud(episodes[0], 0)
    few = register_ee(cloud[:CONFIG.min_points - 1], CONFIG)
    assert not few.ok and few.status == "too_few_points" and few.kappa == 0.0
    assert few.num_points == CONFIG.min_points - 1 and np.all(np.isfinite(few.world_T_ee))
    init = episodes[0].world_T_ee[0]
    held = register_ee(cloud[:3], CONFIG, init_pose=init)
    np.testing.assert_allclose(held.world_T_ee, init)
    empty = register_ee(np.zeros((0, 3)), CONFIG)
    assert empty.status == "too_few_points" and np.all(np.isfinite(empty.world_T_ee))
    nan_rows = np.concatenate([cloud, np.full((5, 3), np.nan)])
    assert register_ee(nan_rows, CONFIG).num_points == min(len(cloud), CONFIG.max_points)


def test_bad_arguments_raise(episodes):
    cloud = true_cloud(episodes[0], 0)
    with pytest.raises(ValueError, match="init_pose"):
        register_ee(cloud, CONFIG, init_pose=np.eye(3))
    with pytest.raises(ValueError, match="openings"):
        register_ee(cloud, CONFIG, openings=())


def test_pose_error_takes_the_gripper_symmetry_into_account():
    truth = make_pose(rotation_x(0.3), [0.1, 0.2, 0.3])
    flipped = truth @ make_pose(rotation_z(np.pi), np.zeros(3))
    assert ee_pose_error(flipped, truth) == pytest.approx((0.0, 0.0), abs=1e-7)
    turned = truth @ make_pose(rotation_x(np.pi), np.zeros(3))  # not a symmetry: fingers the other way
    assert ee_pose_error(turned, truth)[1] == pytest.approx(np.pi)
    shifted = truth.copy()
    shifted[:3, 3] += [0.0, 0.0, 0.01]
    assert ee_pose_error(shifted, truth) == pytest.approx((0.01, 0.0), abs=1e-9)


def test_batched_kabsch_matches_the_reference():
    rng = np.random.default_rng(2)
    src = rng.normal(size=(30, 3))
    poses = [make_pose(random_rotation(rng), rng.normal(size=3)) for _ in range(5)]
    dst = np.stack([src @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 0.01, src.shape) for T in poses])
    weights = rng.uniform(0.1, 1.0, (5, 30))
    batched = batched_kabsch(src, dst, weights)
    for b, d, w in zip(batched, dst, weights):
        np.testing.assert_allclose(b, kabsch(src, d, w), atol=1e-9)


def test_cad_samples_lie_on_the_surface_with_outward_normals():
    box = trimesh.creation.box(extents=(0.02, 0.04, 0.01))
    points, normals = sample_mesh_surface(np.asarray(box.vertices), np.asarray(box.faces), 0.002)
    _, distance, _ = trimesh.proximity.closest_point(box, points)
    assert distance.max() < 1e-9
    assert np.all(np.einsum("ni,ni->n", normals, points) > 0)  # the box is centered on the origin
    assert len(points) == pytest.approx(box.area / 0.002**2, rel=0.1)
