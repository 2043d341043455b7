"""Model answers to notebook 02b's exercises."""

from __future__ import annotations

import numpy as np


def exercise_1(rgb: np.ndarray) -> float:
    """Copy-I_0 PSNR (dB): frame 0 against each frame 1..F-1 of uint8 clips (N, F, H, W, 3), averaged over frames and clips."""
    x = rgb.astype(np.float64)
    mse = ((x[:, 1:] - x[:, :1]) ** 2).mean(axis=(2, 3, 4))  # (N, F - 1)
    return float((10 * np.log10(255.0**2 / mse)).mean())


def exercise_2(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, n: int) -> tuple[list[float], list[float]]:
    """n bootstrap means of a - b: paired (one index set for both), unpaired (one for each)."""
    paired = [float((a - b)[idx].mean()) for idx in rng.integers(0, a.size, (n, a.size))]
    unpaired = [float(rng.choice(a, a.size).mean() - rng.choice(b, b.size).mean()) for _ in range(n)]
    return paired, unpaired


def exercise_2_narrower(correlation: float) -> str:
    """Var(a - b) = Var a + Var b - 2 Cov(a, b): pairing helps when the scores correlate positively."""
    return "paired" if correlation > 0 else "unpaired"
