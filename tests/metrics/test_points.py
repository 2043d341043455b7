"""Chamfer-L1 (Occupancy Networks): identities, a small shift, brute force, uneven sizes."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.metrics.points import chamfer_l1


def _brute(a, b):
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    return 0.5 * (d.min(axis=1).mean() + d.min(axis=0).mean())


def test_identical_sets_zero():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(100, 3))
    assert chamfer_l1(a, a) == 0.0
    assert chamfer_l1(a, a[::-1]) == 0.0  # order does not matter


def test_small_shift_gives_its_length():
    g = np.stack(np.meshgrid(*[np.arange(5.0)] * 3, indexing="ij"), -1).reshape(-1, 3)  # spacing 1
    d = np.array([0.1, -0.05, 0.2])
    assert chamfer_l1(g, g + d) == pytest.approx(np.linalg.norm(d), abs=1e-12)
    # unsquared: doubling the shift doubles the distance (squared would quadruple)
    assert chamfer_l1(g, g + 2 * d) == pytest.approx(2 * np.linalg.norm(d), abs=1e-12)


def test_matches_brute_force_and_asymmetric_sizes():
    rng = np.random.default_rng(1)
    for n, m in ((50, 50), (7, 300), (300, 1)):
        a = rng.normal(size=(n, 3))
        b = rng.normal(0.5, 2.0, size=(m, 3))
        got = chamfer_l1(a, b)
        assert got == pytest.approx(_brute(a, b), rel=1e-12)
        assert got == pytest.approx(chamfer_l1(b, a), rel=1e-12)


def test_hand_made_asymmetric():
    a = np.array([[0.0, 0, 0]])
    b = np.array([[1.0, 0, 0], [3.0, 0, 0]])
    # a->b: 1; b->a: (1 + 3) / 2 = 2 -> 0.5 * (1 + 2) = 1.5
    assert chamfer_l1(a, b) == pytest.approx(1.5)


def test_validation():
    with pytest.raises(ValueError, match="empty"):
        chamfer_l1(np.zeros((0, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        chamfer_l1(np.zeros((4, 2)), np.zeros((4, 3)))
    bad = np.zeros((4, 3))
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="points_b contains NaN"):
        chamfer_l1(np.zeros((4, 3)), bad)
