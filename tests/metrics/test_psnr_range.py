"""PSNR rejects values outside [0, data_range] instead of returning a meaningless number."""

import numpy as np
import pytest

from gem4d_lite.metrics.video import psnr


def test_uint8_values_graded_as_unit_range_are_rejected():
    frames = np.full((2, 8, 8, 3), 200.0)
    with pytest.raises(ValueError, match=r"pred has values outside \[0, data_range=1\] \(min 200, max 200\)"):
        psnr(frames, frames - 10, data_range=1.0)


@pytest.mark.parametrize("which, value", [("pred", -0.5), ("target", 1.5), ("pred", 256.0)])
def test_either_side_out_of_range_is_named(which, value):
    r = 255.0 if value > 2 else 1.0
    good = np.full((4, 4), 0.5 * r)
    bad = good.copy()
    bad[1, 2] = value
    args = (bad, good) if which == "pred" else (good, bad)
    with pytest.raises(ValueError, match=f"{which} has values outside"):
        psnr(*args, data_range=r)


def test_the_range_ends_and_rounding_slack_are_accepted():
    zeros, ones = np.zeros((3, 4, 4)), np.ones((3, 4, 4))
    assert psnr(zeros, ones, 1.0) == pytest.approx(0.0)
    assert psnr(ones * (1 + 1e-9), ones - 0.1, 1.0) == pytest.approx(20.0, abs=1e-6)
    assert psnr(np.full((2, 2), 255, np.uint8), np.full((2, 2), 250, np.uint8), 255) == pytest.approx(
        20 * np.log10(51))
