"""GeometryTeacher, rotation_from_6d, teacher_loss and the evaluation DepthEstimator."""

from __future__ import annotations

import math

import pytest
import torch

from gem4d_lite.models.depth_estimator import DepthEstimator
from gem4d_lite.models.teacher import GeometryTeacher, rotation_from_6d, teacher_loss

torch.set_num_threads(1)

B, FRAMES, SIZE, PATCH, HIDDEN = 2, 3, 32, 16, 32
GRID = SIZE // PATCH


def _teacher(depth=2, feature_layer=None, seed=0):
    torch.manual_seed(seed)
    return GeometryTeacher(image_size=SIZE, num_frames=FRAMES, patch=PATCH, hidden=HIDDEN, depth=depth, heads=4,
                           feature_layer=feature_layer)


def _clip(seed=0, b=B):
    return torch.rand(b, FRAMES, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(seed)) * 2 - 1


def _rotation_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _random_rotations(n, seed=0):
    q, r = torch.linalg.qr(torch.randn(n, 3, 3, generator=torch.Generator().manual_seed(seed), dtype=torch.float64))
    q = q * torch.sign(torch.diagonal(r, dim1=-2, dim2=-1)).unsqueeze(-2)
    return torch.where(torch.linalg.det(q)[:, None, None] < 0, -q, q)  # det +1


def test_output_shapes_and_valid_poses():
    teacher = _teacher()
    with torch.no_grad():
        out = teacher(_clip())
    assert set(out) == {"depth", "log_depth", "motion_logits", "cam0_T_cam"}
    for key in ("depth", "log_depth", "motion_logits"):
        assert out[key].shape == (B, FRAMES, SIZE, SIZE), key
    assert out["cam0_T_cam"].shape == (B, FRAMES, 4, 4)
    assert torch.allclose(out["depth"], out["log_depth"].exp())
    assert (out["depth"] > 0).all()
    pose = out["cam0_T_cam"]
    assert torch.equal(pose[..., 3, :], torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(B, FRAMES, 4))
    rotation = pose[..., :3, :3]
    assert torch.allclose(rotation.transpose(-1, -2) @ rotation, torch.eye(3).expand(B, FRAMES, 3, 3), atol=1e-5)
    assert torch.allclose(torch.linalg.det(rotation), torch.ones(B, FRAMES), atol=1e-5)
    assert pose[..., :3, 3].abs().sum() > 0  # translations are predicted, not left at zero


def test_bad_construction_and_input_raise():
    with pytest.raises(ValueError, match="divisible"):
        GeometryTeacher(image_size=30, num_frames=3, patch=16, hidden=32, depth=2)
    with pytest.raises(ValueError, match="feature_layer"):
        GeometryTeacher(image_size=32, num_frames=3, patch=16, hidden=32, depth=2, feature_layer=3)
    with pytest.raises(ValueError, match="feature_layer"):
        GeometryTeacher(image_size=32, num_frames=3, patch=16, hidden=32, depth=2, feature_layer=0)
    teacher = _teacher()
    with pytest.raises(ValueError, match="rgb"):
        teacher(torch.zeros(B, FRAMES + 1, 3, SIZE, SIZE))  # wrong number of frames
    with pytest.raises(ValueError, match="rgb"):
        teacher.features(torch.zeros(FRAMES, 3, SIZE, SIZE))  # no batch axis


def test_rotation_from_6d_is_orthonormal_with_det_one():
    six = torch.randn(64, 6, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 3
    rotation = rotation_from_6d(six)
    assert rotation.shape == (64, 3, 3)
    assert torch.allclose(rotation.transpose(-1, -2) @ rotation, torch.eye(3, dtype=torch.float64).expand(64, 3, 3),
                          atol=1e-10)
    assert torch.allclose(torch.linalg.det(rotation), torch.ones(64, dtype=torch.float64), atol=1e-10)
    # the first column is the normalized first 3-vector (Gram-Schmidt keeps its direction)
    assert torch.allclose(rotation[..., 0], six[:, :3] / six[:, :3].norm(dim=-1, keepdim=True), atol=1e-12)


def test_rotation_from_6d_recovers_a_rotation_from_its_first_two_columns():
    rotations = _random_rotations(16)
    six = torch.cat([rotations[..., 0], rotations[..., 1]], dim=-1)
    assert torch.allclose(rotation_from_6d(six), rotations, atol=1e-10)
    # scaling the two columns and adding some of the first to the second changes nothing
    distorted = torch.cat([2.5 * rotations[..., 0], 0.3 * rotations[..., 1] + 0.7 * rotations[..., 0]], dim=-1)
    assert torch.allclose(rotation_from_6d(distorted), rotations, atol=1e-10)
    r = _rotation_z(0.4)
    assert torch.allclose(rotation_from_6d(torch.cat([r[:, 0], r[:, 1]])), r, atol=1e-6)


def test_features_shape_and_feature_layer():
    rgb = _clip()
    shallow, deep = _teacher(depth=2, feature_layer=1), _teacher(depth=2)  # same seed: same weights
    assert shallow.feature_layer == 1 and deep.feature_layer == 2
    with torch.no_grad():
        f1, f2 = shallow.features(rgb), deep.features(rgb)
        out = deep(rgb)
    assert f1.shape == f2.shape == (B, FRAMES, GRID * GRID, HIDDEN)
    assert (f1 - f2).abs().max() > 1e-3  # the feature layer matters
    # the last layer's features are exactly what the heads read: norm -> depth head -> unpatch
    with torch.no_grad():
        log_depth = deep._unpatch(deep.depth_head(deep.norm(f2)))
    assert torch.allclose(log_depth, out["log_depth"], atol=1e-5)
    # a 1-block teacher with the same first-block weights gives the shallow features
    one = _teacher(depth=1)
    one.load_state_dict({k: v for k, v in shallow.state_dict().items() if not k.startswith("blocks.1.")})
    with torch.no_grad():
        assert torch.allclose(one.features(rgb), f1, atol=1e-6)


def test_frame_wise_block_keeps_frames_independent_global_block_mixes_them():
    rgb = _clip()
    changed = rgb.clone()
    changed[:, 2] = torch.rand(B, 3, SIZE, SIZE, generator=torch.Generator().manual_seed(5)) * 2 - 1
    frame_only, alternating = _teacher(depth=1), _teacher(depth=2)
    with torch.no_grad():
        a, b = frame_only.features(rgb), frame_only.features(changed)
        # depth 1 = one frame-wise block: frames 0 and 1 do not see frame 2
        assert torch.allclose(a[:, :2], b[:, :2], atol=1e-6)
        assert (a[:, 2] - b[:, 2]).abs().max() > 1e-2
        # depth 2 adds a global block: frame 1 (and 0) now see frame 2
        c, d = alternating.features(rgb), alternating.features(changed)
        assert (c[:, 1] - d[:, 1]).abs().max() > 1e-3
        assert (c[:, 0] - d[:, 0]).abs().max() > 1e-3
        # so do the predicted poses of frame 1
        assert (alternating(rgb)["cam0_T_cam"][:, 1] - alternating(changed)["cam0_T_cam"][:, 1]).abs().max() > 1e-5


def test_reference_embedding_marks_frame_zero_only():
    teacher = _teacher(depth=1)
    rgb = _clip(b=1)
    rgb[:, 1] = rgb[:, 0]  # frames 0 and 1 show the same picture
    with torch.no_grad():
        base = teacher.features(rgb)
        teacher.reference_embed.zero_()
        plain = teacher.features(rgb)
    assert torch.allclose(base[:, 1:], plain[:, 1:], atol=1e-6)  # only frame 0 carries the marker
    assert (base[:, 0] - plain[:, 0]).abs().max() > 1e-4


def test_teacher_loss_values():
    depth = torch.full((1, 2, 4, 4), 2.0)
    moving = torch.zeros(1, 2, 4, 4, dtype=torch.bool)
    moving[..., :2] = True
    target = torch.eye(4).repeat(1, 2, 1, 1)
    target[0, 1, :3, :3] = _rotation_z(math.pi / 2)
    target[0, 1, :3, 3] = torch.tensor([0.1, -0.2, 0.3])
    perfect = {"log_depth": depth.log(), "motion_logits": torch.where(moving, 40.0, -40.0), "cam0_T_cam": target}
    loss, logs = teacher_loss(perfect, depth, moving, target)
    assert loss.item() == pytest.approx(0.0, abs=1e-6)
    # identity poses, log depth off by 0.5, logits 0 (BCE log 2)
    guess = {"log_depth": depth.log() + 0.5, "motion_logits": torch.zeros_like(depth),
             "cam0_T_cam": torch.eye(4).repeat(1, 2, 1, 1)}
    loss, logs = teacher_loss(guess, depth, moving, target)
    assert logs["depth_l1_log"] == pytest.approx(0.5)
    assert logs["motion_bce"] == pytest.approx(math.log(2.0), abs=1e-6)
    assert logs["rotation"] == pytest.approx(4.0 / 2, abs=1e-5)  # ||I - Rz(90)||_F^2 = 4, frame 0 exact
    assert logs["translation_m"] == pytest.approx(0.6 / 2, abs=1e-6)
    assert loss.item() == pytest.approx(0.5 + math.log(2.0) + 10 * (2.0 + 0.3), abs=1e-4)


def test_teacher_loss_falls_when_overfitting_one_clip():
    teacher = _teacher(depth=2)
    g = torch.Generator().manual_seed(3)
    rgb = _clip(b=1)
    depth = 0.5 + 2 * torch.rand(1, FRAMES, SIZE, SIZE, generator=g)
    moving = torch.rand(1, FRAMES, SIZE, SIZE, generator=g) > 0.7
    target = torch.eye(4).repeat(1, FRAMES, 1, 1)
    target[0, 1, :3, :3] = _rotation_z(0.3)
    target[0, 2, :3, :3] = _rotation_z(-0.2)
    target[0, 1:, :3, 3] = torch.tensor([[0.05, 0.0, -0.02], [0.1, 0.03, 0.0]])
    optimizer = torch.optim.Adam(teacher.parameters(), lr=1e-3)
    losses, logs = [], []
    for _ in range(40):
        loss, log = teacher_loss(teacher(rgb), depth, moving, target)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
        logs.append(log)
    assert losses[-1] < 0.1 * losses[0], (losses[0], losses[-1])  # measured: about 0.02
    # every head learns, not only the heavily weighted pose
    for key in ("depth_l1_log", "motion_bce", "rotation", "translation_m"):
        assert logs[-1][key] < 0.9 * logs[0][key], key


def test_depth_estimator_shapes_and_positive_metric_depth():
    torch.manual_seed(0)
    estimator = DepthEstimator(widths=(8, 16, 16))
    images = torch.rand(2, 3, 16, 16) * 2 - 1
    log_depth = estimator(images)
    assert log_depth.shape == (2, 16, 16)
    estimator.train()
    depth = estimator.predict(images)
    assert depth.shape == (2, 16, 16) and (depth > 0).all()
    assert estimator.training  # predict restores the mode
    estimator.eval()
    with torch.no_grad():
        assert torch.allclose(depth, estimator(images).exp())
    with pytest.raises(ValueError, match="images"):
        estimator(torch.zeros(2, 1, 16, 16))
