"""Pinhole camera: conventions (OpenCV axes, pixel centers), round trips, and OpenCV as a reference."""

import math

import cv2
import numpy as np
import pytest
import torch

from gem4d_lite.geometry import camera, se3

W, H = 64, 48


@pytest.fixture
def rng():
    return np.random.default_rng(99)


@pytest.fixture
def K():
    return camera.intrinsics_from_fov(W, H, 60.0)


def _points_in_front(rng, n=100):
    return np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(0.2, 5.0, n)])


def test_project_unproject_round_trip_numpy(rng, K):
    X = _points_in_front(rng)
    uv, z = camera.project(X, K)
    np.testing.assert_allclose(z, X[:, 2])
    np.testing.assert_allclose(camera.unproject(uv, z, K), X, atol=1e-12)
    uv2 = rng.uniform(0, W, (5, 7, 2))  # any batch shape
    d = rng.uniform(0.5, 3, (5, 7))
    back, d2 = camera.project(camera.unproject(uv2, d, K), K)
    np.testing.assert_allclose(back, uv2, atol=1e-12)
    np.testing.assert_allclose(d2, d, atol=1e-15)


def test_project_unproject_round_trip_torch_matches_numpy(rng, K):
    X = _points_in_front(rng)
    uv_np, _ = camera.project(X, K)
    Xt = torch.tensor(X, dtype=torch.float64, requires_grad=True)
    uv_t, z_t = camera.project(Xt, torch.tensor(K))
    assert isinstance(uv_t, torch.Tensor)
    np.testing.assert_allclose(uv_t.detach().numpy(), uv_np, atol=1e-12)
    back = camera.unproject(uv_t, z_t, torch.tensor(K))
    np.testing.assert_allclose(back.detach().numpy(), X, atol=1e-12)
    uv_t.sum().backward()  # differentiable: d u / d x = fx / z
    np.testing.assert_allclose(Xt.grad[:, 0].numpy(), K[0, 0] / X[:, 2], rtol=1e-12)
    # float32 tensors with a numpy K stay float32
    uv32, _ = camera.project(torch.tensor(X, dtype=torch.float32), K)
    assert uv32.dtype == torch.float32
    np.testing.assert_allclose(uv32.numpy(), uv_np, atol=1e-3)


def test_principal_point_is_the_image_center_between_pixel_centers(K):
    assert K[0, 2] == (W - 1) / 2 and K[1, 2] == (H - 1) / 2
    uv, _ = camera.project(np.array([0.0, 0.0, 2.0]), K)
    np.testing.assert_allclose(uv, [(W - 1) / 2, (H - 1) / 2])
    grid = camera.pixel_grid(H, W)
    assert grid.shape == (H, W, 2)
    np.testing.assert_array_equal(grid[0, 0], [0, 0])
    np.testing.assert_array_equal(grid[2, 5], [5, 2])  # (u, v) = (column, row)
    np.testing.assert_allclose(grid.reshape(-1, 2).mean(0), [K[0, 2], K[1, 2]])


@pytest.mark.parametrize("fov", [30.0, 60.0, 90.0, 120.0])
def test_intrinsics_from_fov_spans_the_image_edges(fov):
    K = camera.intrinsics_from_fov(W, H, fov)
    # the top and bottom image edges lie half a pixel beyond the first and last pixel centers
    top = camera.unproject(np.array([K[0, 2], -0.5]), 1.0, K)
    bottom = camera.unproject(np.array([K[0, 2], H - 0.5]), 1.0, K)
    cos = top @ bottom / np.linalg.norm(top) / np.linalg.norm(bottom)
    assert math.degrees(math.acos(cos)) == pytest.approx(fov, abs=1e-9)
    # square pixels: horizontal fov = 2 atan(W / (2 f))
    assert K[0, 0] == K[1, 1]
    fov_x = 2 * math.degrees(math.atan(W / 2 / K[0, 0]))
    assert fov_x == pytest.approx(2 * math.degrees(math.atan(math.tan(math.radians(fov) / 2) * W / H)), abs=1e-9)


def test_look_at_is_a_proper_rotation_with_opencv_axes():
    # camera 2 m behind the origin, looking along world +y, world z up
    world_T_cam = camera.look_at(np.array([0.0, -2.0, 0.0]), np.array([0.0, 0.0, 0.0]))
    R = world_T_cam[:3, :3]
    assert se3.is_rotation(R, atol=1e-12)
    np.testing.assert_allclose(R[:, 2], [0, 1, 0], atol=1e-15)  # z forward = viewing direction
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-15)  # x right = world +x here
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-15)  # y down = world -z
    K = camera.intrinsics_from_fov(W, H, 60.0)
    cam_T_world = se3.invert_pose(world_T_cam)
    target, right, above = np.array([[0, 0, 0.0], [0.3, 0, 0.0], [0, 0, 0.3]])
    X = camera.transform_points(cam_T_world, np.stack([target, right, above]))
    assert np.all(X[:, 2] > 0)  # in front of the camera
    uv, z = camera.project(X, K)
    np.testing.assert_allclose(uv[0], [K[0, 2], K[1, 2]], atol=1e-12)
    np.testing.assert_allclose(z[0], 2.0)
    assert uv[1, 0] > K[0, 2] + 1  # world-right projects right of center
    assert uv[2, 1] < K[1, 2] - 1  # world-up projects above center (smaller row)


def test_look_at_general_pose_keeps_target_on_the_optical_axis(rng):
    for _ in range(10):
        eye, target = rng.uniform(-2, 2, (2, 3))
        world_T_cam = camera.look_at(eye, target)
        assert se3.is_rotation(world_T_cam[:3, :3], atol=1e-12)
        X = camera.transform_points(se3.invert_pose(world_T_cam), target[None])
        np.testing.assert_allclose(X[0, :2], 0.0, atol=1e-12)
        assert X[0, 2] == pytest.approx(np.linalg.norm(target - eye))
        # image "up" (-y of the camera) has a non-negative component along world z
        assert -world_T_cam[2, 1] >= 0


def test_depth_to_points_reconstructs_a_tilted_plane(K):
    # camera above the table looking down at an angle; the table is the world plane z = 0
    eye = np.array([0.3, -1.0, 1.0])
    world_T_cam = camera.look_at(eye, np.array([0.0, 0.2, 0.0]))
    rays = camera.unproject(camera.pixel_grid(H, W), np.ones((H, W)), K)  # z = 1 rays in the camera
    dirs = rays @ world_T_cam[:3, :3].T
    depth = -eye[2] / dirs[..., 2]  # eye + depth * dir hits z = 0; the ray has camera z = 1
    assert np.all(depth > 0) and depth.std() > 0.1  # a genuinely tilted plane
    cam_points = camera.depth_to_points(depth, K)
    np.testing.assert_allclose(cam_points[..., 2], depth)
    world_points = camera.depth_to_points(depth, K, world_T_cam)
    np.testing.assert_allclose(world_points[..., 2], 0.0, atol=1e-12)
    # projecting the reconstructed points back lands on the pixel centers
    uv, _ = camera.project(camera.transform_points(se3.invert_pose(world_T_cam), world_points.reshape(-1, 3)), K)
    np.testing.assert_allclose(uv, camera.pixel_grid(H, W).reshape(-1, 2), atol=1e-9)


def test_projection_matches_cv2_project_points(rng, K):
    world_T_cam = camera.look_at(np.array([0.5, -1.5, 1.2]), np.array([0.0, 0.0, 0.1]))
    cam_T_world = se3.invert_pose(world_T_cam)
    X_world = rng.uniform(-0.4, 0.4, (200, 3))
    X_cam = camera.transform_points(cam_T_world, X_world)
    ours, _ = camera.project(X_cam, K)
    rvec, _ = cv2.Rodrigues(cam_T_world[:3, :3])
    ref, _ = cv2.projectPoints(X_world, rvec, cam_T_world[:3, 3], K, np.zeros(5))
    np.testing.assert_allclose(ours, ref[:, 0, :], atol=1e-9)
    np.testing.assert_allclose(camera.transform_points(world_T_cam, camera.unproject(ours, X_cam[:, 2], K)), X_world,
                               atol=1e-12)


def test_projection_with_skew_is_k_times_x_over_z(rng, K):
    # OpenCV's projectPoints ignores K[0, 1]; the pinhole model p~ ~ K X keeps it
    K_skew = K.copy()
    K_skew[0, 1] = 0.7
    X = _points_in_front(rng)
    homogeneous = X @ K_skew.T
    uv, _ = camera.project(X, K_skew)
    np.testing.assert_allclose(uv, homogeneous[:, :2] / homogeneous[:, 2:], atol=1e-12)
    np.testing.assert_allclose(camera.unproject(uv, X[:, 2], K_skew), X, atol=1e-12)


def test_transform_points_batches_over_poses(rng):
    poses = se3.make_pose(se3.random_rotation(rng, 4), rng.standard_normal((4, 3)))
    X = rng.standard_normal((10, 3))
    out = camera.transform_points(poses, X)
    assert out.shape == (4, 10, 3)
    expected = np.einsum("bij,nj->bni", poses[:, :3, :3], X) + poses[:, None, :3, 3]
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_bad_camera_input_raises():
    with pytest.raises(ValueError, match="width"):
        camera.intrinsics_from_fov(0, 10, 60.0)
    for fov in [0.0, 180.0, -5.0]:
        with pytest.raises(ValueError, match="fov_y_deg"):
            camera.intrinsics_from_fov(10, 10, fov)
    with pytest.raises(ValueError, match="depth must be"):
        camera.depth_to_points(np.ones((2, 3, 4)), np.eye(3))
    with pytest.raises(ValueError, match="coincide"):
        camera.look_at(np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="parallel"):
        camera.look_at(np.zeros(3), np.array([0.0, 0.0, -1.0]))
