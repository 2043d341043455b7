"""What AIDS checks before it runs (aids.pipeline): the clip, the intrinsics and the first camera pose,
and, when grounding fails, whether bad depth hid the object.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.aids.grounding import GroundedObject, Grounding, appearance_mask

LOST = ": treated as lost"  # ends the event of a frame clean_frames zeroed


def clean_frames(rgb: np.ndarray, depth: np.ndarray, events: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """uint8 frames and float depth; non-finite frames are zeroed and reported (treated as lost).

    A frame is lost when its rgb has a non-finite value or its depth has no finite positive value.
    Works on copies: the caller's arrays are never modified.
    """
    rgb = np.array(rgb)
    depth = np.array(depth, dtype=np.float64)
    if rgb.ndim != 4 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb must be (F, H, W, 3), got shape {rgb.shape}")
    if depth.shape != rgb.shape[:3]:
        raise ValueError(f"depth must be {rgb.shape[:3]} to match rgb, got shape {depth.shape}")
    if rgb.dtype != np.uint8:
        rgb_ok = np.isfinite(rgb).all(axis=(1, 2, 3))
        scale = 255.0 if np.nanmax(np.abs(rgb), initial=0.0) <= 1.0 + 1e-6 else 1.0
        rgb = np.where(np.isfinite(rgb), rgb * scale, 0.0).clip(0, 255).astype(np.uint8)
    else:
        rgb_ok = np.ones(len(rgb), dtype=bool)
    flat = depth.reshape(len(depth), -1)
    depth_finite = np.isfinite(flat).any(axis=1)
    with np.errstate(invalid="ignore"):
        depth_ok = (np.isfinite(flat) & (flat > 0)).any(axis=1)
    for t in np.nonzero(~(rgb_ok & depth_ok))[0]:
        what = ("is not finite (rgb has non-finite values)" if not rgb_ok[t]
                else "is not finite (depth is non-finite everywhere)" if not depth_finite[t]
                else "has no depth (zero or negative everywhere)")
        events.append(f"frame {t} {what}{LOST}")
    finite = rgb_ok & depth_ok
    depth = np.where(np.isfinite(depth), depth, 0.0)
    depth[~finite] = 0.0
    rgb[~finite] = 0
    return rgb, depth


def camera_problem(K: np.ndarray, world_T_cam0: np.ndarray) -> str:
    """Why the intrinsics or the first camera pose cannot be used ("" when they can)."""
    K, world_T_cam0 = np.asarray(K, dtype=np.float64), np.asarray(world_T_cam0, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be (3, 3), got shape {K.shape}")
    if world_T_cam0.shape != (4, 4):
        raise ValueError(f"world_T_cam0 must be (4, 4), got shape {world_T_cam0.shape}")
    if not np.isfinite(K).all():
        return f"the intrinsics K are not finite ({int((~np.isfinite(K)).sum())} of 9 entries are NaN or inf)"
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        return f"the intrinsics K have non-positive focal lengths ({K[0, 0]}, {K[1, 1]})"
    if not np.isfinite(world_T_cam0).all():
        return "the first camera pose world_T_cam0 has non-finite entries"
    return ""


def _depth_cause(obj: GroundedObject, rgb: np.ndarray, raw_depth: np.ndarray, config: AIDSConfig) -> str:
    """'depth is non-finite over the <object> in N of F frames' when bad depth hid `obj`, else ""."""
    if obj.found or obj.depthless == 0:
        return ""
    label = obj.name.replace("_", " ")
    bad = []
    for t in range(len(rgb)):
        looks = appearance_mask(rgb[t], obj.color, obj.kind, config.segmentation)
        if (looks & ~np.isfinite(raw_depth[t])).sum() >= config.segmentation.min_pixels:
            bad.append(t)
    if not bad:
        return f"depth is zero or negative over the {label} in frame 0 ({obj.depthless} pixels)"
    return f"depth is non-finite over the {label} in {len(bad)} of {len(rgb)} frames (frames {frame_ranges(bad)})"


def frame_ranges(frames: list[int]) -> str:
    """[0, 1, 2, 5] -> '0-2, 5'."""
    parts, start = [], frames[0]
    for a, b in zip(frames, frames[1:] + [None]):
        if b != a + 1:
            parts.append(f"{start}" if start == a else f"{start}-{a}")
            start = b
    return ", ".join(parts)


def grounding_reasons(grounding: Grounding, rgb: np.ndarray, raw_depth: np.ndarray, config: AIDSConfig) -> str:
    """The reasons grounding failed, with bad depth named as the cause where it was."""
    return "; ".join(_depth_cause(o, rgb, raw_depth, config) or o.reason for o in grounding.objects() if not o.found)
