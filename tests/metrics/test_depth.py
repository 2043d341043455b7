"""Depth metrics: hand-made cases with known AbsRel / deltas, and the two alignments."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.metrics.depth import depth_metrics


def test_known_absrel_and_deltas():
    target = np.array([[1.0, 2.0], [4.0, 10.0]])
    pred = np.array([[1.1, 3.0], [4.0, 5.0]])
    # rel errors 0.1, 0.5, 0, 0.5 -> 0.275; ratios 1.1, 1.5, 1.0, 2.0
    m = depth_metrics(pred, target)
    assert m["abs_rel"] == pytest.approx(0.275, abs=1e-12)
    assert m["delta_1"] == pytest.approx(0.5)  # 1.1, 1.0 < 1.25
    assert m["delta_2"] == pytest.approx(0.75)  # 1.5 < 1.5625, 2.0 is not
    assert set(m) == {"abs_rel", "delta_1", "delta_2"}


def test_delta_threshold_is_strict_and_symmetric():
    target = np.array([1.0, 1.0, 1.0])
    pred = np.array([1.25, 0.8, 1.2])  # 1.25 not < 1.25; 1/0.8 = 1.25 not < 1.25; 1.2 passes
    m = depth_metrics(pred, target)
    assert m["delta_1"] == pytest.approx(1 / 3)
    assert m["delta_2"] == pytest.approx(1.0)


def test_invalid_pixels_ignored():
    target = np.array([1.0, 2.0, 0.0, np.nan, -1.0, 5.0])
    pred = np.array([1.0, 2.0, 99.0, 99.0, 99.0, 100.0])
    valid = np.array([True, True, True, True, True, False])
    m = depth_metrics(pred, target, valid=valid)  # only the first two count
    assert m == {"abs_rel": 0.0, "delta_1": 1.0, "delta_2": 1.0}
    m2 = depth_metrics(pred, target)  # the last pixel now counts: rel err 19
    assert m2["abs_rel"] == pytest.approx(19 / 3)
    assert m2["delta_1"] == pytest.approx(2 / 3)


def test_median_alignment_makes_scaled_prediction_perfect():
    rng = np.random.default_rng(0)
    target = rng.uniform(1, 20, (12, 16))
    pred = 0.37 * target
    assert depth_metrics(pred, target)["delta_1"] == 0.0
    m = depth_metrics(pred, target, align="median")
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    assert m["delta_1"] == 1.0
    # median scaling does not remove a shift
    assert depth_metrics(pred + 3.0, target, align="median")["abs_rel"] > 0.05


def test_lstsq_alignment_makes_scale_and_shift_perfect():
    rng = np.random.default_rng(1)
    target = rng.uniform(1, 20, (12, 16))
    pred = (target - 0.5) / 2.5  # target = 2.5 pred + 0.5
    target_holes = target.copy()
    target_holes[0, :5] = 0.0  # holes must not enter the fit
    pred[0, :5] = 1e3
    m = depth_metrics(pred, target_holes, align="lstsq")
    assert m["abs_rel"] == pytest.approx(0.0, abs=1e-10)
    assert m["delta_1"] == 1.0
    assert depth_metrics(pred, target_holes, align="median")["abs_rel"] > 1e-3


def test_nonpositive_aligned_prediction_fails_delta():
    m = depth_metrics(np.array([-1.0, 1.0]), np.array([1.0, 1.0]))
    assert m["delta_1"] == 0.5 and m["delta_2"] == 0.5
    assert m["abs_rel"] == pytest.approx(1.0)


def test_validation():
    with pytest.raises(ValueError, match="shape mismatch"):
        depth_metrics(np.ones((2, 2)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="pred contains NaN"):
        depth_metrics(np.array([np.nan, 1.0]), np.array([1.0, 1.0]))
    with pytest.raises(ValueError, match="no valid pixels"):
        depth_metrics(np.ones(3), np.zeros(3))
    with pytest.raises(ValueError, match="align"):
        depth_metrics(np.ones(3), np.ones(3), align="scale")
    with pytest.raises(ValueError, match="bool"):
        depth_metrics(np.ones(3), np.ones(3), valid=np.ones(3))
    # NaN prediction at an invalid pixel is fine
    assert depth_metrics(np.array([np.nan, 1.0]), np.array([0.0, 1.0]))["abs_rel"] == 0.0
