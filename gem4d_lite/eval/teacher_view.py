"""What the frozen geometry teachers see in one clip: their depth, camera and motion mask beside the truth.

`teacher_readout(teacher, clip_rgb)` runs a teacher (`checkpoints.loaders.load_teacher`) on one clip and
returns its predictions and its tokens g_0; `teacher_errors` grades them against the simulator's
truth; `token_pca` projects g_0 tokens of several teachers onto shared principal axes so that they
can be drawn as colours. Notebook 02 shows them with `viz.teacher_panel`.
"""

from __future__ import annotations

import numpy as np
import torch

from gem4d_lite.data.images import to_model_images
from gem4d_lite.geometry.se3 import geodesic_distance


@torch.no_grad()
def teacher_readout(teacher, rgb: np.ndarray) -> dict[str, np.ndarray]:
    """One clip uint8 (F, H, W, 3) -> {"depth" (F, H, W) m, "motion" (F, H, W) probability,
    "cam0_T_cam" (F, 4, 4), "tokens" (F, n, hidden) g_0 (all frames; the world model distils 1..F-1)}."""
    teacher.eval()
    images = to_model_images(np.asarray(rgb)[None])
    out = teacher(images)
    return {"depth": out["depth"][0].numpy(), "motion": torch.sigmoid(out["motion_logits"][0]).numpy(),
            "cam0_T_cam": out["cam0_T_cam"][0].numpy(), "tokens": teacher.features(images)[0].numpy()}


def teacher_errors(readout: dict, depth: np.ndarray, moving: np.ndarray, cam0_T_cam: np.ndarray) -> dict[str, float]:
    """Grades against the truth of one clip: depth (F, H, W) m, moving (F, H, W) bool, cam0_T_cam (F, 4, 4).

    Returns depth_abs_rel (mean |d - d*| / d*), motion_iou (prediction > 0.5 against the mask, frames
    1.. where something moves), camera_translation_cm and camera_rotation_deg (mean over frames 1..).
    """
    truth = np.asarray(depth, np.float64)
    abs_rel = float(np.mean(np.abs(readout["depth"] - truth) / np.maximum(truth, 1e-3)))
    predicted, moving = readout["motion"][1:] > 0.5, np.asarray(moving, bool)[1:]
    union = (predicted | moving).sum()
    iou = float((predicted & moving).sum() / union) if union else float("nan")
    pose, true_pose = readout["cam0_T_cam"][1:].astype(np.float64), np.asarray(cam0_T_cam, np.float64)[1:]
    translation = float(np.mean(np.linalg.norm(pose[:, :3, 3] - true_pose[:, :3, 3], axis=1))) * 100
    rotation = float(np.degrees(np.mean([geodesic_distance(a[:3, :3], b[:3, :3]) for a, b in zip(pose, true_pose)])))
    return {"depth_abs_rel": abs_rel, "motion_iou": iou, "camera_translation_cm": translation,
            "camera_rotation_deg": rotation}


def token_pca(tokens: dict[str, np.ndarray], components: int = 3) -> dict[str, np.ndarray]:
    """label -> (F, n, hidden) tokens  ->  label -> (F, n, components) in [0, 1].

    Each label's tokens are centred and projected on their own first principal axes (teachers'
    token spaces are unrelated), then scaled by that label's 1st-99th percentile to [0, 1].
    """
    out = {}
    for label, x in tokens.items():
        flat = x.reshape(-1, x.shape[-1]).astype(np.float64)
        flat = flat - flat.mean(0)
        _, _, vt = np.linalg.svd(flat, full_matrices=False)
        projected = flat @ vt[:components].T
        lo, hi = np.percentile(projected, [1, 99], axis=0)
        out[label] = np.clip((projected - lo) / np.maximum(hi - lo, 1e-12), 0, 1).reshape(*x.shape[:2], components)
    return out


def pick_moving_block_clip(moved_objects: np.ndarray, tasks: np.ndarray | None = None) -> int:
    """Index of the clip (N, F, H, W) whose moved objects cover the most pixels over its frames."""
    return int(np.argmax(np.asarray(moved_objects).sum(axis=(1, 2, 3))))
