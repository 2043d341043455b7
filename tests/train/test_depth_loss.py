"""The evaluation depth estimator's gradient-matching term, on residuals with known answers."""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.train.geometry_jobs import gradient_matching_loss


def test_a_global_scale_error_costs_nothing():
    residual = torch.full((2, 8, 8), 0.3)  # log(d_pred) - log(d_true) = log(1.35) everywhere
    assert gradient_matching_loss(residual).item() == 0.0


def test_a_ramp_costs_its_slope_at_each_scale():
    x = torch.arange(8.0)
    residual = (0.1 * x).expand(1, 8, 8)  # slope 0.1 per pixel along x, none along y
    # levels 0, 1, 2 see the slope per subsampled pixel: 0.1, 0.2, 0.4
    assert gradient_matching_loss(residual).item() == pytest.approx((0.1 + 0.2 + 0.4) / 3)
    assert gradient_matching_loss(residual, scales=1).item() == pytest.approx(0.1)


def test_a_misplaced_edge_costs_more_than_the_same_error_spread_evenly():
    edge = torch.zeros(1, 8, 8)
    edge[:, :, 4:] = 0.2  # the prediction's edge is one step off: half the pixels wrong by 0.2
    even = torch.full((1, 8, 8), 0.1)
    assert edge.abs().mean() == pytest.approx(even.abs().mean())  # per-pixel L1 cannot tell them apart
    assert gradient_matching_loss(edge) > gradient_matching_loss(even)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match=r"\(B, H, W\)"):
        gradient_matching_loss(torch.zeros(8, 8))
