"""Paper Eq. 1 against direct projection of a synthetic scene, and the properties the notebooks teach."""

import numpy as np
import pytest
import torch

from gem4d_lite.geometry import camera, se3
from gem4d_lite.geometry.correspondence import (
    correspond,
    decompose_pixel_motion,
    relative_camera_motion,
    scale_ambiguity,
    scene_flow_in_camera,
)

W, H = 96, 72


def make_scene(seed, n=300, moving=100, camera_moves=True):
    """Points on/above a table, two camera poses, and a rigid motion of the first ``moving`` points."""
    rng = np.random.default_rng(seed)
    K = camera.intrinsics_from_fov(W, H, 55.0)
    X0 = np.column_stack([rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(0.0, 0.3, n)])
    eye0 = np.array([0.2, -1.4, 0.9]) + rng.uniform(-0.1, 0.1, 3)
    world_T_cam0 = camera.look_at(eye0, np.array([0.0, 0.0, 0.1]))
    if camera_moves:
        world_T_cam1 = camera.look_at(eye0 + rng.uniform(-0.15, 0.15, 3), rng.uniform(-0.1, 0.1, 3))
    else:
        world_T_cam1 = world_T_cam0.copy()
    # an object (the first `moving` points) turns about its centroid and slides
    obj = X0[:moving]
    center = obj.mean(0)
    turn = se3.so3_exp(rng.uniform(-0.3, 0.3, 3))
    X1 = X0.copy()
    X1[:moving] = (obj - center) @ turn.T + center + rng.uniform(-0.08, 0.08, 3)
    return dict(K=K, X0=X0, X1=X1, world_T_cam0=world_T_cam0, world_T_cam1=world_T_cam1)


def observe(scene):
    """Pixels and depths of the points in both frames, by direct projection."""
    cam0 = camera.transform_points(se3.invert_pose(scene["world_T_cam0"]), scene["X0"])
    cam1 = camera.transform_points(se3.invert_pose(scene["world_T_cam1"]), scene["X1"])
    p0, d0 = camera.project(cam0, scene["K"])
    p1, d1 = camera.project(cam1, scene["K"])
    assert np.all(d0 > 0.3) and np.all(d1 > 0.3)
    return p0, d0, p1, d1


def eq1_inputs(scene):
    p0, d0, p1, d1 = observe(scene)
    R, T = relative_camera_motion(scene["world_T_cam0"], scene["world_T_cam1"])
    dX = scene_flow_in_camera(scene["X0"], scene["X1"], scene["world_T_cam1"])
    return p0, d0, scene["K"], R, T, dX


@pytest.mark.parametrize("seed", range(5))
def test_correspond_reproduces_direct_projection(seed):
    scene = make_scene(seed)
    p0, d0, p1, d1 = observe(scene)
    p, D, K, R, T, dX = eq1_inputs(scene)
    p1_eq1, d1_eq1 = correspond(p, D, K, R, T, dX)
    np.testing.assert_allclose(p1_eq1, p1, atol=1e-9, rtol=0)
    np.testing.assert_allclose(d1_eq1, d1, atol=1e-12, rtol=0)
    # the moving points really moved in the image beyond what the camera explains
    p1_static, _ = correspond(p, D, K, R, T)
    assert np.abs(p1_static[:100] - p1[:100]).max() > 1.0
    np.testing.assert_allclose(p1_static[100:], p1[100:], atol=1e-9, rtol=0)


def test_relative_motion_and_scene_flow_match_their_definitions():
    scene = make_scene(11)
    R, T = relative_camera_motion(scene["world_T_cam0"], scene["world_T_cam1"])
    cam1_T_cam0 = se3.invert_pose(scene["world_T_cam1"]) @ scene["world_T_cam0"]
    np.testing.assert_allclose(R, cam1_T_cam0[:3, :3], atol=1e-14)
    np.testing.assert_allclose(T, cam1_T_cam0[:3, 3], atol=1e-14)
    dX = scene_flow_in_camera(scene["X0"], scene["X1"], scene["world_T_cam1"])
    R1 = scene["world_T_cam1"][:3, :3]
    np.testing.assert_allclose(dX, (scene["X1"] - scene["X0"]) @ R1, atol=1e-15)
    assert np.all(dX[100:] == 0.0)  # static points have no scene flow
    # batched poses
    poses0 = np.stack([scene["world_T_cam0"], scene["world_T_cam1"]])
    Rb, Tb = relative_camera_motion(poses0, poses0[::-1])
    np.testing.assert_allclose(Rb[0], R, atol=1e-14)
    np.testing.assert_allclose(Rb[1], R.T, atol=1e-14)
    np.testing.assert_allclose(Tb[1], -R.T @ T, atol=1e-14)


def test_sideways_camera_shift_gives_the_stereo_disparity():
    # camera 1 = camera 0 moved b meters along its own x axis: disparity f b / D, no vertical motion
    K = camera.intrinsics_from_fov(W, H, 55.0)
    b = 0.1
    rng = np.random.default_rng(3)
    p = rng.uniform(0, W, (50, 2))
    D = rng.uniform(0.5, 4.0, 50)
    R, T = relative_camera_motion(np.eye(4), se3.make_pose(np.eye(3), [b, 0.0, 0.0]))
    np.testing.assert_allclose(T, [-b, 0, 0])
    p1, d1 = correspond(p, D, K, R, T)
    np.testing.assert_allclose(p[:, 0] - p1[:, 0], K[0, 0] * b / D, atol=1e-12)
    np.testing.assert_allclose(p1[:, 1], p[:, 1], atol=1e-12)
    np.testing.assert_allclose(d1, D)


@pytest.mark.parametrize("seed", range(3))
def test_decomposition_sums_to_total(seed):
    scene = make_scene(seed)
    p0, _, p1, _ = observe(scene)
    parts = decompose_pixel_motion(*eq1_inputs(scene))
    assert set(parts) == {"rotation", "translation", "object", "total"}
    np.testing.assert_allclose(parts["total"], p1 - p0, atol=1e-9, rtol=0)
    summed = parts["rotation"] + parts["translation"] + parts["object"]
    np.testing.assert_allclose(summed, parts["total"], atol=1e-9, rtol=0)
    # every term is there: the camera turned, moved, and an object moved
    for key in ["rotation", "translation"]:
        assert np.abs(parts[key]).max() > 1.0
    assert np.abs(parts["object"][:100]).max() > 1.0
    np.testing.assert_allclose(parts["object"][100:], 0.0, atol=1e-9)


def test_rotation_term_is_independent_of_depth_and_translation_term_is_not():
    p, D, K, R, T, dX = eq1_inputs(make_scene(5))
    base = decompose_pixel_motion(p, D, K, R, T, dX)
    other_depth = decompose_pixel_motion(p, D * np.random.default_rng(0).uniform(0.2, 5.0, D.shape), K, R, T, dX)
    np.testing.assert_array_equal(other_depth["rotation"], base["rotation"])
    halved = decompose_pixel_motion(p, 0.5 * D, K, R, T, dX)
    np.testing.assert_array_equal(halved["rotation"], base["rotation"])
    assert np.abs(halved["translation"] - base["translation"]).max() > 1.0
    # the parallax depends on T / D only: scale both and it stays
    scaled = decompose_pixel_motion(p, 3.0 * D, K, R, 3.0 * T, dX)
    np.testing.assert_allclose(scaled["translation"], base["translation"], atol=1e-9, rtol=0)
    # the rotation term is the limit of the static correspondence at infinite depth
    far, _ = correspond(p, 1e9 * D, K, R, T)
    np.testing.assert_allclose(far - p, base["rotation"], atol=1e-6, rtol=0)


def test_pure_camera_rotation_has_no_translation_term():
    scene = make_scene(8, camera_moves=False)
    # turn camera 1 about its own center: same eye, different direction
    turned = scene["world_T_cam0"].copy()
    turned[:3, :3] = turned[:3, :3] @ se3.so3_exp(np.array([0.05, -0.08, 0.1]))
    scene["world_T_cam1"] = turned
    scene["X1"] = scene["X0"]  # static scene
    p, D, K, R, T, dX = eq1_inputs(scene)
    np.testing.assert_allclose(T, 0.0, atol=1e-15)
    parts = decompose_pixel_motion(p, D, K, R, T, dX)
    np.testing.assert_allclose(parts["translation"], 0.0, atol=1e-9)
    np.testing.assert_allclose(parts["object"], 0.0, atol=1e-12)
    assert np.abs(parts["rotation"]).max() > 3.0
    _, _, p1, _ = observe(scene)
    np.testing.assert_allclose(parts["rotation"], p1 - p, atol=1e-9)


@pytest.mark.parametrize("scale", [0.1, 0.5, 2.0, 37.0])
def test_scale_ambiguity_leaves_pixels_identical_while_depths_differ(scale):
    p, D, K, R, T, dX = eq1_inputs(make_scene(2))
    p1, d1 = correspond(p, D, K, R, T, dX)
    D_s, T_s, dX_s = scale_ambiguity(D, T, dX, scale)
    p1_s, d1_s = correspond(p, D_s, K, R, T_s, dX_s)
    np.testing.assert_allclose(p1_s, p1, atol=1e-9, rtol=0)
    np.testing.assert_allclose(d1_s, scale * d1, rtol=1e-12)
    assert np.abs(d1_s - d1).min() > 0.01  # a different scene: every depth changed
    # scaling only the depth (not T and dX) is visible in the pixels
    p1_wrong, _ = correspond(p, D_s, K, R, T, dX)
    assert np.abs(p1_wrong - p1).max() > 0.5
    assert scale_ambiguity(D, T, None, scale)[2] is None


def test_torch_and_numpy_agree():
    p, D, K, R, T, dX = eq1_inputs(make_scene(4))
    p1, d1 = correspond(p, D, K, R, T, dX)
    tp = torch.tensor(p, requires_grad=True)
    tp1, td1 = correspond(tp, torch.tensor(D), torch.tensor(K), torch.tensor(R), torch.tensor(T), torch.tensor(dX))
    assert isinstance(tp1, torch.Tensor) and tp1.dtype == torch.float64
    np.testing.assert_allclose(tp1.detach().numpy(), p1, atol=1e-10)
    np.testing.assert_allclose(td1.detach().numpy(), d1, atol=1e-12)
    tp1.sum().backward()
    assert torch.isfinite(tp.grad).all()
    # numpy K / R / T mixed with torch pixels and depth
    tp1_mixed, _ = correspond(torch.tensor(p), torch.tensor(D), K, R, T, dX)
    np.testing.assert_allclose(tp1_mixed.numpy(), p1, atol=1e-10)
    parts = decompose_pixel_motion(*eq1_inputs(make_scene(4)))
    tparts = decompose_pixel_motion(torch.tensor(p), torch.tensor(D), K, R, T, torch.tensor(dX))
    for key in parts:
        np.testing.assert_allclose(tparts[key].numpy(), parts[key], atol=1e-10)
    scene = make_scene(4)
    tR, tT = relative_camera_motion(torch.tensor(scene["world_T_cam0"]), torch.tensor(scene["world_T_cam1"]))
    np.testing.assert_allclose(tR.numpy(), R, atol=1e-14)
    np.testing.assert_allclose(tT.numpy(), T, atol=1e-14)
    tdX = scene_flow_in_camera(torch.tensor(scene["X0"]), torch.tensor(scene["X1"]), torch.tensor(scene["world_T_cam1"]))
    np.testing.assert_allclose(tdX.numpy(), dX, atol=1e-14)


def test_batched_correspondence_matches_per_item():
    scenes = [make_scene(s) for s in (20, 21)]
    inputs = [eq1_inputs(s) for s in scenes]
    stacked = [np.stack([inp[i] for inp in inputs]) for i in (0, 1, 3, 4, 5)]
    p1b, d1b = correspond(stacked[0], stacked[1], inputs[0][2], *stacked[2:])
    for b, inp in enumerate(inputs):
        p1, d1 = correspond(*inp)
        np.testing.assert_allclose(p1b[b], p1, atol=1e-12)
        np.testing.assert_allclose(d1b[b], d1, atol=1e-12)


def test_bad_input_raises_clear_errors():
    p, D, K, R, T, dX = eq1_inputs(make_scene(0))
    with pytest.raises(ValueError, match=r"pixels_t must have shape \(\.\.\., 2\), got shape \(300, 3\)"):
        correspond(np.zeros((300, 3)), D, K, R, T)
    with pytest.raises(ValueError, match="depth_t must have shape"):
        correspond(p, D[:10], K, R, T)
    with pytest.raises(ValueError, match="depth_t must be positive"):
        correspond(p, -D, K, R, T)
    with pytest.raises(ValueError, match="K must have shape"):
        correspond(p, D, np.eye(4), R, T)
    with pytest.raises(ValueError, match="R must have shape"):
        correspond(p, D, K, np.eye(4), T)
    with pytest.raises(ValueError, match="T must have shape"):
        correspond(p, D, K, R, np.zeros(4))
    with pytest.raises(ValueError, match="scene_flow must have shape"):
        correspond(p, D, K, R, T, dX[:5])
    bad = D.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="depth_t contains non-finite"):
        correspond(p, bad, K, R, T)
    with pytest.raises(ValueError, match="pixels_t contains non-finite"):
        decompose_pixel_motion(torch.tensor(np.where(p > 50, np.inf, p)), torch.tensor(D), K, R, T)
    with pytest.raises(ValueError, match="world_T_cam_t1 must have shape"):
        relative_camera_motion(np.eye(4), np.eye(3))
    with pytest.raises(ValueError, match="must have one shape"):
        scene_flow_in_camera(np.zeros((5, 3)), np.zeros((4, 3)), np.eye(4))
    for s in [0.0, -1.0, np.nan]:
        with pytest.raises(ValueError, match="scale"):
            scale_ambiguity(D, T, dX, s)
