"""Notebook 02b's checks pass the model answers and reject wrong ones."""

import numpy as np
import pytest

from gem4d_lite.exercises import nb02b as checks
from gem4d_lite.solutions import nb02b as solutions

RGB = np.random.default_rng(3).integers(0, 256, (3, 5, 8, 8, 3), dtype=np.uint8)


def test_copy_first():
    checks.check_copy_first(solutions.exercise_1, RGB)
    with pytest.raises(AssertionError):  # PSNR of the mean MSE instead of the mean PSNR
        checks.check_copy_first(lambda rgb: float(10 * np.log10(255.0**2 / ((rgb[:, 1:].astype(float) - rgb[:, :1]) ** 2).mean())), RGB)
    with pytest.raises(AssertionError):
        checks.check_copy_first(solutions.exercise_1, RGB, table_value=0.0)


def test_bootstrap():
    a, b = checks.correlated_scores(0.6, n=24, seed=5)
    checks.check_bootstrap(solutions.exercise_2, solutions.exercise_2_narrower, a, b)
    swapped = lambda a, b, rng, n: solutions.exercise_2(a, b, rng, n)[::-1]
    with pytest.raises(AssertionError):
        checks.check_bootstrap(swapped, solutions.exercise_2_narrower, a, b)
    with pytest.raises(AssertionError):
        checks.check_bootstrap(solutions.exercise_2, lambda r: "paired", a, b)  # right only for r > 0
