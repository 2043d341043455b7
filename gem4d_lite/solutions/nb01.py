"""Model answers to notebook 01's exercises."""

from __future__ import annotations

import numpy as np


def exercise_1(K: np.ndarray) -> dict[str, float]:
    """Pixel shifts (px) of principal-point pixels at 2.5 m and 0.5 m: a 1° pan moves both by f tan(1°);
    a 1 cm slide moves each by f T / D."""
    f = float(K[0, 0])
    return {"rotation_far_px": f * np.tan(np.radians(1.0)), "rotation_near_px": f * np.tan(np.radians(1.0)),
            "translation_far_px": f * 0.01 / 2.5, "translation_near_px": f * 0.01 / 0.5}


def exercise_2(depth_ratio: float) -> dict[str, float]:
    """Scaling every length by s multiplies depths by s and leaves the frames alone: s = the ratio, and so is the block's travel."""
    return {"scale": depth_ratio, "block_motion_ratio": depth_ratio}


def exercise_3(shift_m: float, stripe_angle_deg: float) -> float:
    """The along-stripe part of B's step, the one no pixel shows (m)."""
    return shift_m * float(np.cos(np.radians(stripe_angle_deg)))
