"""The time convention of gem4d_lite.flow.path and its input checks."""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.flow.path import interpolate, sample_times, target_velocity


def _pair(shape=(3, 5, 2), seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(shape, generator=g), torch.randn(shape, generator=g)


def test_t0_is_data_and_t1_is_noise():
    x, eps = _pair()
    assert torch.equal(interpolate(x, eps, torch.zeros(3)), x)
    assert torch.equal(interpolate(x, eps, torch.ones(3)), eps)


def test_t_broadcasts_per_sample():
    x, eps = _pair()
    t = torch.tensor([0.0, 0.25, 1.0])
    xt = interpolate(x, eps, t)
    torch.testing.assert_close(xt[1], 0.75 * x[1] + 0.25 * eps[1])
    torch.testing.assert_close(xt[0], x[0])
    torch.testing.assert_close(xt[2], eps[2])


def test_straight_path_velocity_is_target_velocity():
    x, eps = _pair()
    t = torch.tensor([0.1, 0.5, 0.9], requires_grad=True)
    # d x_t / d t per sample by autograd: sum over trailing dims of the Jacobian-vector product.
    xt = interpolate(x, eps, t)
    v = target_velocity(x, eps)
    for b in range(3):
        (grad,) = torch.autograd.grad(xt[b].sum(), t, retain_graph=True)
        torch.testing.assert_close(grad[b], v[b].sum())
    # And by finite difference, element-wise.
    h = 1e-3
    t0 = torch.tensor([0.3, 0.3, 0.3])
    fd = (interpolate(x, eps, t0 + h) - interpolate(x, eps, t0 - h)) / (2 * h)
    torch.testing.assert_close(fd, eps - x, atol=1e-3, rtol=1e-3)
    torch.testing.assert_close(v, eps - x)


def test_logit_normal_times_biased_to_noise():
    t = sample_times(20000, torch.Generator().manual_seed(0))
    assert t.shape == (20000,)
    assert (t > 0).all() and (t < 1).all()
    assert t.mean() > 0.6  # E[sigmoid(0.8 + 0.8 z)] ~ 0.67
    assert t.median() > 0.65  # median = sigmoid(0.8) ~ 0.69
    u = sample_times(20000, torch.Generator().manual_seed(0), schedule="uniform")
    assert (u >= 0).all() and (u < 1).all() and abs(u.mean().item() - 0.5) < 0.02


def test_sample_times_is_reproducible():
    a = sample_times(8, torch.Generator().manual_seed(5))
    b = sample_times(8, torch.Generator().manual_seed(5))
    assert torch.equal(a, b)


@pytest.mark.parametrize(
    "t, match",
    [
        (torch.tensor([0.5, 1.5, 0.0]), r"\[0, 1\]"),
        (torch.tensor([-0.1, 0.5, 0.0]), r"\[0, 1\]"),
        (torch.tensor([0.5, float("nan"), 0.0]), "finite"),
        (torch.tensor([0.5, 0.5]), r"shape \(B,\)"),
        (torch.zeros(3, 1), r"shape \(B,\)"),
    ],
)
def test_interpolate_rejects_bad_times(t, match):
    x, eps = _pair()
    with pytest.raises(ValueError, match=match):
        interpolate(x, eps, t)


def test_shape_mismatch_and_bad_schedule_raise():
    x, _ = _pair()
    with pytest.raises(ValueError, match="same shape"):
        interpolate(x, torch.zeros(3, 5, 3), torch.zeros(3))
    with pytest.raises(ValueError, match="same shape"):
        target_velocity(x, torch.zeros(3, 5))
    with pytest.raises(ValueError, match="schedule"):
        sample_times(4, schedule="cosine")
    with pytest.raises(ValueError, match="batch"):
        sample_times(0)
    with pytest.raises(ValueError, match="std"):
        sample_times(4, std=0.0)
