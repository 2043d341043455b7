"""Checks for notebook 02c (the loss lab): tracks from per-patch displacements, the ridge probe."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gem4d_lite.eval.loss_lab import LabData, apply_probe, ridge_probe
from gem4d_lite.exercises import call


def reference_tracks(tracks0: np.ndarray, patch: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """(F, P, 2): tracks0 (P, 2) at frame 0, then tracks0 + displacement[f - 1, patch] (displacement (F - 1, n, 2))."""
    return np.concatenate([tracks0[None], tracks0[None] + displacement[:, patch]], 0)


def check_tracks_from_patches(answer: Callable, data: LabData) -> str:
    """Exercise 1: ``answer(tracks0, patch, displacement)`` -> (F, P, 2) on each clip's true patch displacements."""
    errors = []
    for i in range(min(len(data), 4)):
        tracks0 = data.tracks[i, 0].astype(np.float64)
        yours = np.asarray(call(answer, tracks0, data.patch[i], data.displacement[i]), float)
        truth = reference_tracks(tracks0, data.patch[i], data.displacement[i])
        assert yours.shape == truth.shape, f"clip {i}: shape {yours.shape}, expected {truth.shape} (frames, tracks, 2)"
        assert np.allclose(yours, truth, atol=1e-4), (f"clip {i}: your tracks are up to "
                                                      f"{np.abs(yours - truth).max():.2f} px off; frame f moves each "
                                                      "track by displacement[f - 1] of the patch it starts in")
        ok = data.visible[i, 1:] & data.visible[i, :1]
        errors.append(np.linalg.norm(truth[1:] - data.tracks[i, 1:], axis=-1)[ok].mean())
    return (f"with the true per-patch displacements the tracks are {np.mean(errors):.2f} px from the exact ones (the "
            "patch oracle): a patch's points do not all move alike, since the floor's image motion shrinks with depth")


def check_ridge_probe(answer: Callable, seed: int = 0) -> str:
    """Exercise 2: ``answer(x, y, ridge)`` -> (h + 1, k) weights; compared through their predictions on new features."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(300, 12)) + 2.0  # an offset, so that the intercept matters
    y = x @ rng.normal(size=(12, 2)) + 3.0 + 0.1 * rng.normal(size=(300, 2))
    new = rng.normal(size=(50, 12)) + 2.0
    for ridge in (1e-2, 1.0):
        w = np.asarray(call(answer, x, y, ridge), float)
        assert w.shape == (13, 2), f"W should be (h + 1, k) = (13, 2), got {w.shape}"
        mine, ref = apply_probe(w, new), apply_probe(ridge_probe(x, y, ridge), new)
        assert np.allclose(mine, ref, atol=1e-6), (f"ridge {ridge}: predictions differ by up to "
                                                   f"{np.abs(mine - ref).max():.3g}; solve (X1^T X1 + ridge M I) W = X1^T Y "
                                                   "with X1 = [x, 1]")
    return ("W = (X1^T X1 + λ M I)^-1 X1^T Y with X1 = [X, 1]; the lab fits it on the training clips' m_t and grades it "
            "on held-out clips, so a high R^2 means the information is linearly there, not memorized")
