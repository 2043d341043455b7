"""Checks for notebook 02b (evaluation protocol): the copy-I_0 floor, paired against unpaired intervals."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gem4d_lite.eval.competence import clip_psnr
from gem4d_lite.exercises import call


def check_copy_first(answer: Callable[[np.ndarray], float], rgb: np.ndarray, table_value: float | None = None) -> str:
    """Exercise 1: ``answer(rgb)`` -> the copy-I_0 PSNR (dB) of uint8 clips (N, F, H, W, 3); also on random clips."""
    rng = np.random.default_rng(0)
    noisy = np.clip(rgb[:2].astype(int) + rng.integers(-40, 41, rgb[:2].shape), 0, 255).astype(np.uint8)
    for clips in (rgb, noisy):
        reference = float(np.mean([clip_psnr(np.repeat(c[:1], len(c), axis=0), c) for c in clips]))
        yours = float(call(answer, clips))
        assert abs(yours - reference) < 1e-6, (f"you get {yours:.4f} dB, the floor is {reference:.4f} dB: PSNR per frame "
                                               "1..F-1 against frame 0, then the mean over frames and over clips")
    if table_value is not None:
        assert abs(reference_floor := float(call(answer, rgb)) - table_value) < 1e-6, (reference_floor, table_value)
    return (f"the copy-I_0 floor is {float(call(answer, rgb)):.3f} dB on these clips; a model must beat it before its "
            "PSNR means anything")


def interval_width(samples) -> float:
    """Width of the central 95 % of a bootstrap distribution."""
    return float(np.subtract(*np.percentile(np.asarray(samples, float), [97.5, 2.5])))


def reference_widths(a: np.ndarray, b: np.ndarray, n: int = 4000, seed: int = 1) -> tuple[float, float]:
    """(paired, unpaired) 95 % interval widths of mean(a) - mean(b) by the bootstrap."""
    rng = np.random.default_rng(seed)
    paired = [(a - b)[idx].mean() for idx in rng.integers(0, a.size, (n, a.size))]
    unpaired = [rng.choice(a, a.size).mean() - rng.choice(b, b.size).mean() for _ in range(n)]
    return interval_width(paired), interval_width(unpaired)


def correlated_scores(r: float, n: int = 40, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Two per-episode score vectors (n,) with correlation about ``r`` (a shared episode difficulty)."""
    rng = np.random.default_rng(seed)
    shared, own_a, own_b = rng.normal(size=(3, n))
    return np.sqrt(abs(r)) * shared + np.sqrt(1 - abs(r)) * own_a, np.sign(r) * np.sqrt(abs(r)) * shared + np.sqrt(1 - abs(r)) * own_b


def check_bootstrap(answer: Callable, narrower: Callable[[float], str], a: np.ndarray, b: np.ndarray) -> str:
    """Exercise 2: ``answer(a, b, rng, n)`` -> (paired, unpaired) bootstrap means of a - b; ``narrower(r)`` -> which
    interval is narrower when the two rows' per-episode scores correlate at r."""
    cases = {"these episodes": (np.asarray(a, float), np.asarray(b, float)), "r = +0.8": correlated_scores(0.8),
             "r = -0.8": correlated_scores(-0.8)}
    widths = {}
    for name, (x, y) in cases.items():
        paired, unpaired = call(answer, x, y, np.random.default_rng(0), 2000)
        assert len(paired) == len(unpaired) == 2000, "2000 bootstrap means each"
        ref_p, ref_u = reference_widths(x, y)
        assert abs(interval_width(paired) - ref_p) <= 0.2 * ref_p + 1e-9, f"{name}: paired: resample one index set for both"
        assert abs(interval_width(unpaired) - ref_u) <= 0.2 * ref_u + 1e-9, f"{name}: unpaired: two independent index sets"
        widths[name] = (ref_p, ref_u)
    for r in (0.8, -0.8):
        ref_p, ref_u = widths[f"r = {r:+.1f}"]
        expected = "paired" if ref_p < ref_u else "unpaired"
        assert call(narrower, r) == expected, f"at r = {r:+.1f} the {expected} interval is the narrower"
    r = float(np.corrcoef(a, b)[0, 1])
    p, u = widths["these episodes"]
    return (f"widths paired {p:.4f}, unpaired {u:.4f} here (r = {r:.2f}). Var(a - b) = Var a + Var b - 2 Cov(a, b): "
            "pairing cancels the shared part (an easy scene is easy for every model), so with r > 0 the paired "
            "interval is the narrower one, and with r < 0 the wider")
