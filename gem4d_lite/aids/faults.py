"""Fault injection: the artifacts of generated video that AIDS is designed to survive.

Every fault leaves frame 0 alone (it is the real observation the rollout starts from) and
returns the corrupted frames, the matching depth maps, `source_frame` (F',): which original frame
each output frame shows (-1 for a fake), and `truth_frame` (F',): the original frame whose true pose
each output frame is scored against. They differ only on a fake: a collapsed frame shows no original
frame, but it was faked from frame t (its own patches, at time t), so frame t's pose is its truth and
every frame is scored. Given the clip's true EE poses, `inject_fault` carries them along
(`FaultyClip.world_T_ee`, the pose of each output frame's truth frame).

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
    source_frame: np.ndarray  # (F',) int: original frame index of each frame, -1 for a fake
    description: str
    truth_frame: np.ndarray | None = None  # (F',) int: the original frame a frame's truth comes from (never -1)
    world_T_ee: np.ndarray | None = None  # (F', 4, 4) true EE pose of each frame, when the clip's poses were given

    def __post_init__(self):
        if self.truth_frame is None:  # a frame that shows an original frame is scored against it
            src = np.asarray(self.source_frame)
            self.truth_frame = np.where(src >= 0, src, np.arange(len(src)))


def _pick_frame(num_frames: int, rng: np.random.Generator) -> int:
    return int(rng.integers(2, num_frames - 1)) if num_frames > 3 else num_frames - 1


def inject_fault(rgb: np.ndarray, depth: np.ndarray, fault: str, strength: float = 1.0,
                 rng: np.random.Generator | None = None, ee_masks: np.ndarray | None = None,
                 world_T_ee: np.ndarray | None = None) -> FaultyClip:
    """Apply one fault to a clip. strength scales it (1.0 = the default severity).

    rgb (F, H, W, 3) uint8, depth (F, H, W); `ee_masks` (F, H, W) bool places the occluder on the
    end effector (for "occlusion"; without it the occluder sits at the image center); `world_T_ee`
    (F, 4, 4), the clip's true EE poses, comes back as the true pose of every output frame (a fake's
    from the frame it was faked from).
    """
    clip = _inject(rgb, depth, fault, strength, rng, ee_masks)
    if world_T_ee is not None:
        world_T_ee = np.asarray(world_T_ee)
        if world_T_ee.shape != (len(rgb), 4, 4):
            raise ValueError(f"world_T_ee must be ({len(rgb)}, 4, 4), got {world_T_ee.shape}")
        clip.world_T_ee = world_T_ee[clip.truth_frame].copy()
    return clip


def _inject(rgb: np.ndarray, depth: np.ndarray, fault: str, strength: float, rng: np.random.Generator | None,
            ee_masks: np.ndarray | None) -> FaultyClip:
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
        truth = index.copy()  # faked from frame t: its pose at time t is the fake's truth
        index[t] = -1
        return FaultyClip(rgb, depth, index, f"frame {t} collapsed (patches shuffled + noise)", truth)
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
