"""Model answers to notebook 02c's exercises."""

from __future__ import annotations

import numpy as np


def exercise_1(tracks0: np.ndarray, patch: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """Frame 0 is tracks0 (P, 2); frame f adds displacement[f - 1, patch] ((F - 1, n, 2) indexed per track)."""
    return np.concatenate([tracks0[None], tracks0[None] + displacement[:, patch]], axis=0)


def exercise_2(x: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    """Ridge regression with an intercept column: (X1^T X1 + ridge M I) W = X1^T Y."""
    x1 = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    return np.linalg.solve(x1.T @ x1 + ridge * len(x) * np.eye(x1.shape[1]), x1.T @ y)
