"""Linear probes of m_t: how much scene geometry the video backbone's mid-level tokens hold.

- :func:`probe_targets`: per-token scene quantities of a clip (inverse depth, camera-induced
  horizontal pixel motion, fraction of moving pixels);
- :func:`linear_probe`: the held-out R^2 of a ridge regression from m_t tokens to them;
- :func:`mid_features` / :func:`probe_report`: m_t of held-out clips and the probes' R^2 on them
  (mini Table 3's probe rows, notebook 02); :func:`probe_sentence` compares two reports in words.
"""

from __future__ import annotations

import numpy as np
import torch

from gem4d_lite.flow.path import interpolate
from gem4d_lite.geometry.camera import project, transform_points, unproject
from gem4d_lite.geometry.se3 import invert_pose
from gem4d_lite.models.vae import encode_clips
from gem4d_lite.models.world_model import rollout_noise

PROBE_LABELS = {"inverse_depth": "inverse depth", "camera_motion_u": "camera motion (u)",
                "moving_fraction": "moving fraction"}  # probe_report's keys, in words


def probe_targets(depth: np.ndarray, moving: np.ndarray, cam0_T_cam: np.ndarray, K: np.ndarray,
                  patch: int = 16) -> np.ndarray:
    """Per-token scene quantities of the generated frames 1..F-1 of one clip.

    Args:
        depth: (F, H, W) meters; moving: (F, H, W) bool; cam0_T_cam: (F, 4, 4); K: (3, 3).
        patch: pixels per token side.

    Returns:
        (F-1, (H/patch) * (W/patch), 3): mean inverse depth [1/m]; mean horizontal motion [px]
        each pixel would have from frame f-1 to f if the scene were static (Eq. 1 with dX = 0,
        i.e. the camera-induced part); fraction of moving pixels.
    """
    f, h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    pixels = np.stack([u.ravel(), v.ravel()], axis=-1)
    out = []
    for frame in range(1, f):
        points = unproject(pixels, depth[frame - 1].astype(np.float64).ravel(), K)  # camera frame-1 coords
        cur_T_prev = invert_pose(cam0_T_cam[frame].astype(np.float64)) @ cam0_T_cam[frame - 1]
        moved_pixels, _ = project(transform_points(cur_T_prev, points), K.astype(np.float64))
        du = (moved_pixels[:, 0] - pixels[:, 0]).reshape(h, w)
        maps = np.stack([1.0 / depth[frame].astype(np.float64), du, moving[frame].astype(np.float64)])
        pooled = maps.reshape(3, h // patch, patch, w // patch, patch).mean(axis=(2, 4))
        out.append(pooled.reshape(3, -1).T)
    return np.stack(out)


def linear_probe(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray,
                 ridge: float = 1e-2) -> np.ndarray:
    """Held-out R^2 per target of a ridge regression (features standardized on the train set).

    x: (N, D) features; y: (N, K) targets. Returns (K,) R^2 = 1 - SSE / SST on the test set.
    """
    mean, std = train_x.mean(0), train_x.std(0) + 1e-8
    a = np.c_[(train_x - mean) / std, np.ones(len(train_x))]
    b = np.c_[(test_x - mean) / std, np.ones(len(test_x))]
    weights = np.linalg.solve(a.T @ a + ridge * len(a) * np.eye(a.shape[1]), a.T @ train_y)
    residual = ((b @ weights - test_y) ** 2).sum(0)
    total = ((test_y - test_y.mean(0)) ** 2).sum(0)
    return 1.0 - residual / np.maximum(total, 1e-12)


@torch.no_grad()
def mid_features(video, vae, tokenizer, clips, t: float = 0.5, seed: int = 0) -> np.ndarray:
    """m_t tokens of held-out clips at flow time ``t``: (N, F-1, tokens per frame, hidden).

    The clean future latents are noised to time t with per-clip seeded noise, as in training (a video
    DiT with depth channels, ``tesseract``, also gets every frame's depth latent, as in training).
    """
    video.eval()
    latents = encode_clips(vae, clips.rgb)
    if video.depth_channels:
        latents = torch.cat([latents, video.depth_latent(torch.from_numpy(clips.depth.astype(np.float32)))], dim=2)
    noise = rollout_noise([seed + i for i in range(len(clips))], video)
    times = torch.full((len(clips),), float(t))
    x_t = interpolate(video.to_flow_space(latents[:, 1:], latents[:, 0]), noise, times)
    _, m_t = video(x_t, times, latents[:, 0], tokenizer.encode(list(clips.instructions)), return_mid=True)
    frames = video.num_frames
    return m_t.view(len(clips), frames, -1, m_t.shape[-1]).numpy()


def probe_report(features: np.ndarray, clips, train_fraction: float = 0.5) -> dict[str, float]:
    """R^2 of linear probes from m_t tokens to :func:`probe_targets`, split by CLIP (held-out clips).

    features: (N, F-1, n, D) from :func:`mid_features`. Returns {"inverse_depth", "camera_motion_u",
    "moving_fraction"} -> R^2 on the held-out clips.
    """
    targets = np.stack([probe_targets(clips.depth[i].astype(np.float64), clips.moving[i], clips.cam0_T_cam[i],
                                      clips.K) for i in range(len(clips))])
    split = max(1, int(len(clips) * train_fraction))
    x, y = features.reshape(len(clips), -1, features.shape[-1]), targets.reshape(len(clips), -1, targets.shape[-1])
    r2 = linear_probe(x[:split].reshape(-1, x.shape[-1]), y[:split].reshape(-1, y.shape[-1]),
                      x[split:].reshape(-1, x.shape[-1]), y[split:].reshape(-1, y.shape[-1]))
    return dict(zip(PROBE_LABELS, map(float, r2)))


def probe_sentence(reports: dict[str, dict[str, float]], baseline: str, other: str, tolerance: float = 0.02) -> str:
    """A sentence per target comparing ``other``'s R^2 with ``baseline``'s, worded from the numbers."""
    parts = []
    for name, label in PROBE_LABELS.items():
        a, b = reports[baseline][name], reports[other][name]
        verdict = ("about the same as" if abs(b - a) <= tolerance else "higher than" if b > a else "lower than")
        parts.append(f"{label}: {other} {b:.2f} is {verdict} {baseline} {a:.2f}")
    return "; ".join(parts) + f" (differences within {tolerance} called 'about the same')."
