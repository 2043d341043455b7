"""PSNR, SSIM (against scikit-image) and the Frechet distance (against closed forms)."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.metrics import structural_similarity

from gem4d_lite.metrics.video import frechet_distance, frechet_distance_from_stats, psnr, ssim


# ------------------------------------------------------------------ PSNR


def test_psnr_known_constant_error():
    x = np.full((4, 16, 16, 3), 0.5)
    # error 0.1 everywhere, range 1 -> MSE 0.01 -> 20 dB
    assert psnr(x + 0.1, x, data_range=1.0) == pytest.approx(20.0, abs=1e-9)
    # range 255, error 5.1 -> 10 log10(255^2 / 5.1^2) = 20 log10(50)
    assert psnr(x * 255 + 5.1, x * 255, data_range=255) == pytest.approx(20 * np.log10(50), abs=1e-9)


def test_psnr_frame_mean_differs_from_clip():
    t = np.zeros((2, 8, 8))
    p = t.copy()
    p[0] += 0.1  # frame 0: MSE 0.01 -> 20 dB
    p[1] += 0.01  # frame 1: MSE 1e-4 -> 40 dB
    assert psnr(p, t, 1.0, reduction="frame_mean") == pytest.approx(30.0, abs=1e-9)
    assert psnr(p, t, 1.0, reduction="clip") == pytest.approx(10 * np.log10(1 / ((0.01 + 1e-4) / 2)), abs=1e-9)
    assert psnr(t, t, 1.0) == np.inf


def test_psnr_validation():
    with pytest.raises(ValueError, match="shape mismatch"):
        psnr(np.zeros((4, 4)), np.zeros((4, 5)), 1.0)
    bad = np.zeros((4, 4))
    bad[1, 1] = np.nan
    with pytest.raises(ValueError, match="pred contains NaN"):
        psnr(bad, np.zeros((4, 4)), 1.0)
    with pytest.raises(ValueError, match="data_range"):
        psnr(np.zeros((4, 4)), np.zeros((4, 4)), 0.0)
    with pytest.raises(ValueError, match="reduction"):
        psnr(np.zeros((4, 4)), np.zeros((4, 4)), 1.0, reduction="mean")


# ------------------------------------------------------------------ SSIM


def _sk(a, b, r, color):
    kw = dict(gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=r)
    if color:
        kw["channel_axis"] = -1
    return structural_similarity(a, b, **kw)


def _structured(h=48, w=40):
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    img = 0.5 + 0.3 * np.sin(xx / 3.0) * np.cos(yy / 5.0) + 0.15 * ((xx // 8 + yy // 8) % 2)
    return np.clip(img, 0, 1)


def test_ssim_matches_skimage_random_gray_and_color():
    rng = np.random.default_rng(0)
    for shape, color in (((37, 45), False), ((32, 29, 3), True)):
        a = rng.random(shape)
        b = np.clip(a + rng.normal(0, 0.2, shape), 0, 1)
        ours = ssim(a, b, data_range=1.0)
        assert ours == pytest.approx(_sk(a, b, 1.0, color), abs=1e-6)
        assert 0.0 < ours < 0.9  # noisy copy: clearly below 1


def test_ssim_matches_skimage_structured_and_uint8_range():
    rng = np.random.default_rng(1)
    a = _structured()
    b = np.clip(0.9 * a + 0.05 + rng.normal(0, 0.03, a.shape), 0, 1)
    assert ssim(a, b, 1.0) == pytest.approx(_sk(a, b, 1.0, False), abs=1e-6)
    ac = np.stack([a, a[::-1], a[:, ::-1]], axis=-1)
    bc = np.stack([b, b[::-1], b[:, ::-1]], axis=-1)
    assert ssim(ac, bc, 1.0) == pytest.approx(_sk(ac, bc, 1.0, True), abs=1e-6)
    # data range matters: same images in 0..255 with data_range 255 give the same SSIM
    assert ssim(255 * ac, 255 * bc, 255) == pytest.approx(ssim(ac, bc, 1.0), abs=1e-9)
    assert ssim(255 * ac, 255 * bc, 255) == pytest.approx(_sk(255 * ac, 255 * bc, 255, True), abs=1e-6)


def test_ssim_identity_and_clip():
    a = _structured()
    assert ssim(a, a, 1.0) == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(2)
    clip = rng.random((3, 20, 24, 1))
    noisy = np.clip(clip + rng.normal(0, 0.1, clip.shape), 0, 1)
    expect = np.mean([_sk(clip[t, ..., 0], noisy[t, ..., 0], 1.0, False) for t in range(3)])
    assert ssim(clip, noisy, 1.0) == pytest.approx(expect, abs=1e-6)


def test_ssim_validation():
    with pytest.raises(ValueError, match="shape mismatch"):
        ssim(np.zeros((16, 16)), np.zeros((16, 17)), 1.0)
    with pytest.raises(ValueError, match="at least 11"):
        ssim(np.zeros((10, 16)), np.zeros((10, 16)), 1.0)
    bad = np.zeros((16, 16))
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="target contains NaN"):
        ssim(np.zeros((16, 16)), bad, 1.0)


# ------------------------------------------------------------------ Frechet distance


def test_frechet_identical_sets_zero_and_symmetric():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(200, 16)) @ rng.normal(size=(16, 16))
    b = rng.normal(1.0, 2.0, size=(150, 16))
    assert abs(frechet_distance(a, a)) < 1e-6
    fab, fba = frechet_distance(a, b), frechet_distance(b, a)
    assert fab > 1.0
    assert fab == pytest.approx(fba, rel=1e-8)


def test_frechet_closed_form_1d_and_diagonal():
    # 1D: (m1 - m2)^2 + (s1 - s2)^2
    assert frechet_distance_from_stats([1.0], [[4.0]], [-2.0], [[9.0]]) == pytest.approx(9.0 + 1.0, abs=1e-10)
    # diagonal: sum over dims of (m1 - m2)^2 + (s1 - s2)^2
    m1, m2 = np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0, -1.0])
    s1, s2 = np.array([1.0, 2.0, 0.5]), np.array([3.0, 2.0, 1.5])
    expect = np.sum((m1 - m2) ** 2 + (s1 - s2) ** 2)
    got = frechet_distance_from_stats(m1, np.diag(s1**2), m2, np.diag(s2**2))
    assert got == pytest.approx(expect, abs=1e-10)
    # equal (non-diagonal) covariances: only the mean term remains
    c = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert frechet_distance_from_stats([0, 0], c, [3, 4], c) == pytest.approx(25.0, abs=1e-9)


def test_frechet_samples_match_stats_and_population():
    rng = np.random.default_rng(4)
    m1, m2 = np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0, -1.0])
    s1, s2 = np.array([1.0, 2.0, 0.5]), np.array([3.0, 2.0, 1.5])
    a = m1 + s1 * rng.normal(size=(20000, 3))
    b = m2 + s2 * rng.normal(size=(20000, 3))
    got = frechet_distance(a, b)
    stats = frechet_distance_from_stats(a.mean(0), np.cov(a, rowvar=False), b.mean(0), np.cov(b, rowvar=False))
    assert got == pytest.approx(stats, rel=1e-12)
    population = np.sum((m1 - m2) ** 2 + (s1 - s2) ** 2)  # 15.0
    assert got == pytest.approx(population, rel=0.03)


def test_frechet_complex_guard_and_validation():
    # sqrtm(diag(1, -1)) = diag(1, i): imaginary part 1 > 1e-3 -> refuse
    with pytest.raises(ValueError, match="imaginary"):
        frechet_distance_from_stats([0, 0], np.diag([1.0, -1.0]), [0, 0], np.eye(2))
    with pytest.raises(ValueError, match="dimension mismatch"):
        frechet_distance(np.zeros((5, 3)), np.zeros((5, 4)))
    bad = np.ones((5, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="features_b contains NaN"):
        frechet_distance(np.ones((5, 3)), bad)
    with pytest.raises(ValueError, match="at least 2 rows"):
        frechet_distance(np.ones((1, 3)), np.ones((5, 3)))


def test_frechet_small_n_singular_covariance_is_finite():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(4, 10)), rng.normal(size=(4, 10))  # N < D: singular covariances
    fd = frechet_distance(a, b)
    assert np.isfinite(fd) and fd > 0
