"""Checks for notebook 01 (correspondence geometry): pixel shifts of R and T, the scale ambiguity, the aperture gap."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gem4d_lite.exercises import call
from gem4d_lite.geometry.correspondence import decompose_pixel_motion
from gem4d_lite.geometry.se3 import rotation_y
from gem4d_lite.world import ambiguity

SHIFT_KEYS = ("rotation_far_px", "rotation_near_px", "translation_far_px", "translation_near_px")


def reference_pixel_shifts(K: np.ndarray, far_m: float = 2.5, near_m: float = 0.5) -> dict[str, float]:
    """How far (px) a principal-point pixel at ``far_m`` / ``near_m`` moves for a 1° pan about y and a 1 cm slide right."""
    center = np.repeat(np.asarray(K, float)[:2, 2][None], 2, 0)
    depths = np.array([far_m, near_m])
    pan = decompose_pixel_motion(center, depths, K, rotation_y(np.radians(1.0)), np.zeros(3))["total"]
    slide = decompose_pixel_motion(center, depths, K, np.eye(3), np.array([-0.01, 0.0, 0.0]))["total"]
    norms = np.linalg.norm(np.concatenate([pan, slide]), axis=1)
    return dict(zip(SHIFT_KEYS, map(float, norms)))


def check_pixel_shifts(answer: Callable[[np.ndarray], dict], K: np.ndarray) -> str:
    """Exercise 1: ``answer(K)`` -> the four shifts in px; checked for K and for K with twice the focal length."""
    for k in (np.asarray(K, float), np.diag([2.0, 2.0, 1.0]) @ np.asarray(K, float)):
        yours, truth = call(answer, k), reference_pixel_shifts(k)
        missing = set(SHIFT_KEYS) - set(yours)
        assert not missing, f"your dict lacks {sorted(missing)}"
        for name in SHIFT_KEYS:
            assert abs(float(yours[name]) - truth[name]) < 0.02, (
                f"{name} with f = {k[0, 0]:.1f} px: you say {float(yours[name]):.3f} px; think about which term "
                "divides by the depth")
    truth = reference_pixel_shifts(K)
    return (f"a 1° pan moves both points {truth['rotation_far_px']:.2f} px (no depth in it); a 1 cm slide moves the "
            f"far point {truth['translation_far_px']:.2f} px and the near one {truth['translation_near_px']:.2f} px "
            f"({truth['translation_near_px'] / truth['translation_far_px']:.0f}x: parallax scales like T / D)")


def travel_ratio(pair: ambiguity.AmbiguityPair, owner: str = "blue_block") -> float:
    """Mean 3D travel of ``owner``'s track points from the first to the last frame, B over A."""
    mine = pair.track_owner == owner
    travel = lambda pts: np.linalg.norm(pts[-1, mine] - pts[0, mine], axis=-1).mean()
    return float(travel(pair.points_b) / travel(pair.points_a))


def check_scale(answer: Callable[[float], dict], depth_ratios: tuple[float, ...] = (3.0, 1.5)) -> str:
    """Exercise 2: ``answer(depth_ratio)`` -> {"scale", "block_motion_ratio"}; rendered and measured for each ratio."""
    lines = []
    for wanted in depth_ratios:
        yours = call(answer, wanted)
        scale, motion = float(yours["scale"]), float(yours["block_motion_ratio"])
        assert scale > 0, f"depth ratio {wanted}: the scale must be positive, got {scale}"
        pair = ambiguity.scale_ambiguity_pair(scale=scale, num_frames=3)
        ratio = float(np.median(pair.depth_b / pair.depth_a))
        assert np.isclose(ratio, wanted, rtol=1e-4), f"depth ratio {wanted}: your scale {scale:g} gives depths x{ratio:.3f}"
        max_diff = int(np.abs(pair.rgb_a.astype(int) - pair.rgb_b.astype(int)).max())
        assert max_diff <= 1, f"scale {scale:g}: the frames differ by {max_diff} levels"
        measured = travel_ratio(pair)
        assert abs(motion - measured) < 1e-3, (f"depth ratio {wanted}: the block's travel ratio is not {motion:g}; "
                                                "B is A with every length multiplied by the scale")
        lines.append(f"depths x{wanted:g} -> s = {scale:g}, block travels x{measured:.3f} (frames differ by <= {max_diff} level)")
    return "; ".join(lines) + ". Any s > 0 leaves the frames alone, and every length (depth, size, motion) scales by s"


def measured_gap(shift_m: float, stripe_angle_deg: float) -> float:
    """Mean distance (m) between corresponding floor points of the aperture pair's A and B after one frame."""
    pair = ambiguity.aperture_pair(shift=shift_m, stripe_angle_deg=stripe_angle_deg, num_frames=2)
    return float(np.linalg.norm(pair.points_b[1] - pair.points_a[1], axis=-1).mean())


def check_hidden_motion(answer: Callable[[float, float], float],
                        cases: tuple[tuple[float, float], ...] = ((0.05, 30.0), (0.04, 60.0))) -> str:
    """Exercise 3: ``answer(shift_m, stripe_angle_deg)`` -> the gap in meters; rendered and measured per case."""
    lines = []
    for shift, angle in cases:
        yours, truth = float(call(answer, shift, angle)), measured_gap(shift, angle)
        assert abs(yours - truth) < 1e-4, (f"shift {shift} m at {angle:g}°: you say {yours:.4f} m; split B's step into "
                                           "the parts along and across the stripes")
        lines.append(f"{shift} m at {angle:g}° -> {truth:.4f} m")
    return ("; ".join(lines) + ". Only the part across the stripes changes pixels; the part along them, "
            "shift x cos(angle), is invisible to any pixel loss")
