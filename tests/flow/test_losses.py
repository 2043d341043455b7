"""Flow-matching MSE (with token masks) and REPA's negative cosine alignment."""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.flow.losses import flow_matching_loss, negative_cosine_alignment


def _data(seed=0, shape=(2, 6, 4)):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(shape, generator=g), torch.randn(shape, generator=g)


def test_loss_is_mse_to_noise_minus_data():
    x, eps = _data()
    assert flow_matching_loss(eps - x, x, eps).item() == 0.0
    pred = eps - x + 2.0
    loss = flow_matching_loss(pred, x, eps)
    assert loss.ndim == 0
    assert loss.item() == pytest.approx(4.0)


def test_masked_loss_ignores_unmasked_tokens():
    x, eps = _data()
    target = eps - x
    mask = torch.zeros(2, 6, dtype=torch.bool)
    mask[0, 1] = mask[1, 4] = True
    pred = target.clone()
    pred[~mask] += 100.0  # garbage where the mask is off
    pred[0, 1] += 1.0
    pred[1, 4] += 3.0
    # mean over the 2 selected tokens x 4 channels: (4*1 + 4*9) / 8 = 5
    assert flow_matching_loss(pred, x, eps, mask).item() == pytest.approx(5.0)
    assert flow_matching_loss(pred, x, eps, mask.float()).item() == pytest.approx(5.0)


def test_masked_loss_gradient_only_on_masked_tokens():
    x, eps = _data()
    mask = torch.zeros(2, 6)
    mask[:, :2] = 1.0
    pred = torch.zeros_like(x, requires_grad=True)
    flow_matching_loss(pred, x, eps, mask).backward()
    assert (pred.grad[:, 2:] == 0).all()
    assert (pred.grad[:, :2] != 0).any()


def test_flow_loss_bad_input_raises():
    x, eps = _data()
    with pytest.raises(ValueError, match="predicted_velocity"):
        flow_matching_loss(torch.zeros(2, 6, 3), x, eps)
    with pytest.raises(ValueError, match="same shape"):
        flow_matching_loss(x, x, eps[:, :3])
    with pytest.raises(ValueError, match="mask must match"):
        flow_matching_loss(x, x, eps, torch.ones(2, 5))
    with pytest.raises(ValueError, match="selects no entries"):
        flow_matching_loss(x, x, eps, torch.zeros(2, 6, dtype=torch.bool))
    with pytest.raises(ValueError, match=">= 0"):
        flow_matching_loss(x, x, eps, -torch.ones(2, 6))


def test_negative_cosine_identical_scaled_and_orthogonal():
    a, _ = _data()
    assert negative_cosine_alignment(a, 3.7 * a).item() == pytest.approx(-1.0, abs=1e-6)
    assert negative_cosine_alignment(a, -a).item() == pytest.approx(1.0, abs=1e-6)
    e0 = torch.zeros(2, 6, 4)
    e0[..., 0] = 1.0
    e1 = torch.zeros(2, 6, 4)
    e1[..., 1] = 5.0
    assert negative_cosine_alignment(e0, e1).item() == pytest.approx(0.0, abs=1e-7)


def test_negative_cosine_normalizes_over_channels_not_tokens():
    a, _ = _data()
    # Rescale each TOKEN by a different factor: per-token (channel) normalization is
    # invariant to that; normalizing over the token axis would not be.
    scales = torch.linspace(0.1, 10.0, 6).reshape(1, 6, 1)
    assert negative_cosine_alignment(a, a * scales).item() == pytest.approx(-1.0, abs=1e-6)
    # Half the tokens aligned, half anti-aligned: mean over tokens gives 0, with big
    # anti-aligned tokens that would dominate an unnormalized sum.
    b = a.clone()
    b[:, 3:] *= -100.0
    assert negative_cosine_alignment(a, b).item() == pytest.approx(0.0, abs=1e-6)


def test_negative_cosine_bad_input_raises():
    with pytest.raises(ValueError, match="same shape"):
        negative_cosine_alignment(torch.zeros(2, 6, 4), torch.zeros(2, 6, 5))
    with pytest.raises(ValueError, match=r"\(\.\.\., N, C\)"):
        negative_cosine_alignment(torch.zeros(4), torch.zeros(4))
