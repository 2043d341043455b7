"""Model answers to notebook 03's exercises."""

from __future__ import annotations

import numpy as np


def exercise_1() -> dict:
    """With delta = 1 the drop test never fires, so s_t < tau re-anchors instead; the replay still succeeds on the clean clip."""
    return {"event_kind": "re-anchor", "succeeds": True}


def exercise_2(kappa: np.ndarray, kappa_floor: float, kappa_star: float) -> list[int]:
    """Frames t >= 1 whose fit clears the floor but not kappa* (an unregistered frame has no kappa and is rejected outright)."""
    return [t for t in range(1, len(kappa)) if np.isfinite(kappa[t]) and kappa_floor <= kappa[t] < kappa_star]


def exercise_3(fake: dict, eps_t: float, eps_R: float, kappa_star: float, kappa_floor: float) -> bool:
    """A registered fit is accepted when it clears the floor and either kappa* or the jump test."""
    if not np.isfinite(fake["jump_t"]) or fake["kappa"] < kappa_floor:
        return False
    return fake["kappa"] >= kappa_star or (fake["jump_t"] <= eps_t and fake["jump_R"] <= eps_R)
