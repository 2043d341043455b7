"""Model answers to notebook 04's exercises."""

from __future__ import annotations

import numpy as np


def exercise_1(success: np.ndarray, tasks: np.ndarray) -> dict[str, float]:
    """Rates per task and overall of booleans (S, K, N) whose episodes have ``tasks`` (N,)."""
    rates = {str(task): float(success[:, :, tasks == task].mean()) for task in np.unique(tasks)}
    rates["all"] = float(success.mean())
    return rates


def exercise_2(trajectory: np.ndarray, truth: np.ndarray) -> float:
    """Median over frames (NaN frames left out) of |t_extracted - t_true| (m); (F, 4, 4) each."""
    errors = np.linalg.norm(trajectory[:, :3, 3] - truth[:, :3, 3], axis=1)
    return float(np.median(errors[np.isfinite(errors)]))
