"""Fault injection: the artifacts of generated video that AIDS is designed to survive.

Every fault leaves frame 0 alone (it is the real observation the rollout starts from) and
returns the corrupted frames, the matching depth maps, and `source_frame` (F',): which original
frame each output frame shows, so that pose errors are measured against the right truth.

Depth follows the picture: a collapsed frame gets collapsed depth, an occluder gets the depth of
a flat patch in front of the scene, dropped or duplicated frames drop or duplicate their depth.
Blur and pixel noise leave the geometry (true depth) untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

FAULTS = ("none", "blur", "noise", "drop", "duplicate", "collapse", "occlusion")


@dataclass
class FaultyClip:
    rgb: np.ndarray  # (F', H, W, 3) uint8
    depth: np.ndarray  # (F', H, W) float32 meters
    source_frame: np.ndarray  # (F',) int: original frame index of each frame
    description: str


def _pick_frame(num_frames: int, rng: np.random.Generator) -> int:
    return int(rng.integers(2, num_frames - 1)) if num_frames > 3 else num_frames - 1


def inject_fault(rgb: np.ndarray, depth: np.ndarray, fault: str, strength: float = 1.0,
                 rng: np.random.Generator | None = None, ee_masks: np.ndarray | None = None) -> FaultyClip:
    """Apply one fault to a clip. strength scales it (1.0 = the default severity).

    rgb (F, H, W, 3) uint8, depth (F, H, W); `ee_masks` (F, H, W) bool places the occluder on the
    end effector (for "occlusion"; without it the occluder sits at the image center).
    """
    if fault not in FAULTS:
        raise ValueError(f"unknown fault {fault!r}; choose one of {', '.join(FAULTS)}")
    if not np.isfinite(strength) or strength < 0:
        raise ValueError(f"strength must be a finite number >= 0, got {strength}")
    rng = rng or np.random.default_rng(0)
    rgb, depth = rgb.copy(), depth.astype(np.float32).copy()
    F, H, W = rgb.shape[:3]
    index = np.arange(F)
    if fault == "none" or strength == 0:
        return FaultyClip(rgb, depth, index, "clean")
    if fault == "blur":
        sigma = 1.2 * strength
        for t in range(1, F):
            rgb[t] = cv2.GaussianBlur(rgb[t], (0, 0), sigma)
        return FaultyClip(rgb, depth, index, f"Gaussian blur sigma {sigma:.1f} px on frames 1..{F - 1}")
    if fault == "noise":
        sd = 20.0 * strength
        noisy = rgb[1:].astype(np.float64) + rng.normal(0, sd, rgb[1:].shape)
        rgb[1:] = np.clip(noisy, 0, 255).astype(np.uint8)
        return FaultyClip(rgb, depth, index, f"Gaussian pixel noise sd {sd:.0f}/255 on frames 1..{F - 1}")
    t = _pick_frame(F, rng)
    if fault == "drop":
        keep = np.delete(index, t)
        return FaultyClip(rgb[keep], depth[keep], keep, f"frame {t} dropped")
    if fault == "duplicate":
        rgb[t], depth[t] = rgb[t - 1], depth[t - 1]
        index[t] = t - 1
        return FaultyClip(rgb, depth, index, f"frame {t} replaced by a copy of frame {t - 1}")
    if fault == "collapse":
        # a generative collapse: the frame dissolves into a shuffle of its own 8x8 patches plus noise
        patches = rgb[t].reshape(H // 8, 8, W // 8, 8, 3).swapaxes(1, 2).reshape(-1, 8, 8, 3)
        order = rng.permutation(len(patches))
        shuffled = patches[order].reshape(H // 8, W // 8, 8, 8, 3).swapaxes(1, 2).reshape(H, W, 3)
        rgb[t] = np.clip(shuffled + rng.normal(0, 25 * strength, shuffled.shape), 0, 255).astype(np.uint8)
        dpatches = depth[t].reshape(H // 8, 8, W // 8, 8).swapaxes(1, 2).reshape(-1, 8, 8)
        depth[t] = dpatches[order].reshape(H // 8, W // 8, 8, 8).swapaxes(1, 2).reshape(H, W)
        index[t] = -1
        return FaultyClip(rgb, depth, index, f"frame {t} collapsed (patches shuffled + noise)")
    # occlusion: a gray patch in front of the end effector on two consecutive frames
    for k in (t, min(t + 1, F - 1)):
        if ee_masks is not None and ee_masks[k].any():
            v, u = np.nonzero(ee_masks[k])
            cu, cv_ = int(np.median(u)), int(np.median(v))
        else:
            cu, cv_ = W // 2, H // 2
        half = max(1, int(round(3 * strength)))
        rows = slice(max(cv_ - half, 0), cv_ + half + 1)
        cols = slice(max(cu - half - 2, 0), cu + 1)  # covers about half of the gripper
        rgb[k, rows, cols] = (90, 90, 96)
        depth[k, rows, cols] = 0.3
    return FaultyClip(rgb, depth, index, f"EE partly occluded on frames {t}-{min(t + 1, F - 1)}")
