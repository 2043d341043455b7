"""Notebook 02c's checks pass the model answers and reject wrong ones."""

import numpy as np
import pytest

from gem4d_lite.eval.loss_lab import make_lab_data
from gem4d_lite.exercises import nb02c as checks
from gem4d_lite.solutions import nb02c as solutions


def test_tracks_from_patches():
    data = make_lab_data(2, seed=5, num_tracks=64)
    checks.check_tracks_from_patches(solutions.exercise_1, data)
    off_by_one = lambda t0, p, d: np.concatenate([t0[None], t0[None] + np.roll(d, 1, axis=0)[:, p]], 0)
    with pytest.raises(AssertionError):
        checks.check_tracks_from_patches(off_by_one, data)
    with pytest.raises(AssertionError):  # the whole clip's mean motion instead of the patch's
        checks.check_tracks_from_patches(lambda t0, p, d: np.concatenate([t0[None], t0[None] + d.mean(1, keepdims=True)], 0), data)


def test_ridge_probe():
    checks.check_ridge_probe(solutions.exercise_2)
    no_intercept = lambda x, y, r: np.vstack([np.linalg.solve(x.T @ x + r * len(x) * np.eye(x.shape[1]), x.T @ y), np.zeros((1, y.shape[1]))])
    with pytest.raises(AssertionError):
        checks.check_ridge_probe(no_intercept)
