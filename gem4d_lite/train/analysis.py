"""What the geometry loss does to the video backbone: gradient decomposition (paper Eq. 8)
and linear probes of m_t. Pure functions, called by notebook 02's widgets and by tests.

- :func:`gradient_decomposition`: for one batch, the backbone gradient of L_vid (appearance),
  alpha times the gradient that reaches the backbone THROUGH m_t from L_geo (geometry), their
  norms, their cosine, and the check that the joint gradient is their sum.
- :func:`probe_targets` / :func:`linear_probe`: per-token scene quantities of a clip (inverse
  depth, camera-induced horizontal pixel motion, fraction of moving pixels) and the held-out R^2
  of a ridge regression from m_t tokens to them.
"""

from __future__ import annotations

import numpy as np
import torch

from gem4d_lite.geometry.camera import project, transform_points, unproject
from gem4d_lite.geometry.se3 import invert_pose
from gem4d_lite.train.world_model_job import JointObjective


def _backbone_parameters(objective: JointObjective) -> list[torch.nn.Parameter]:
    return [p for p in objective.video.parameters() if p.requires_grad]


def gradient_decomposition(objective: JointObjective, batch: dict) -> dict[str, float]:
    """Eq. 8 on one batch: ``grad L = grad L_vid + alpha * (dL_geo/dm_t)(dm_t/dtheta)``.

    Returns norms of the appearance and geometry-induced backbone gradients, their cosine,
    the relative error of the decomposition against the joint gradient, and the losses.
    """
    params = _backbone_parameters(objective)
    l_vid, m_t = objective.video_loss(batch)
    appearance = torch.autograd.grad(l_vid, params, retain_graph=True, allow_unused=True)
    l_geo = objective.geometry_loss(batch, m_t)
    d_m = torch.autograd.grad(l_geo, m_t, retain_graph=True)[0]
    through_m = torch.autograd.grad(m_t, params, grad_outputs=d_m, retain_graph=True, allow_unused=True)
    joint = torch.autograd.grad(l_vid + objective.config.alpha * l_geo, params, allow_unused=True)

    def flat(grads):
        return torch.cat([(g if g is not None else torch.zeros_like(p)).flatten() for g, p in zip(grads, params)])

    a, g, j = flat(appearance), objective.config.alpha * flat(through_m), flat(joint)
    return {
        "L_vid": l_vid.item(), "L_geo": l_geo.item(),
        "appearance_norm": a.norm().item(), "geometry_norm": g.norm().item(),
        "cosine": torch.nn.functional.cosine_similarity(a, g, dim=0).item(),
        "decomposition_error": ((a + g - j).norm() / j.norm().clamp_min(1e-12)).item(),
    }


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

    The clean future latents are noised to time t with per-clip seeded noise, as in training.
    """
    from gem4d_lite.flow.path import interpolate
    from gem4d_lite.models.world_model import rollout_noise
    from gem4d_lite.train.world_model_job import encode_clips

    video.eval()
    latents = encode_clips(vae, clips.rgb)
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
    return dict(zip(("inverse_depth", "camera_motion_u", "moving_fraction"), map(float, r2)))


def short_run(clips, vae, alpha: float = 1.0, mask_ratio: float = 0.25, mid_block: int = 2, steps: int = 40,
              variant: str = "dep", seed: int = 0, batch_size: int = 8, lr: float = 4e-4, hidden: int = 64,
              depth: int = 4, every: int = 5) -> list[dict]:
    """A short joint training run from scratch that records, every ``every`` steps, the losses and the
    Eq. 8 gradient decomposition (appearance vs geometry-induced norms and cosine).

    ``variant="dep"`` (depth tokens as g_0) needs no teacher. For an alpha = 0 baseline keep the
    variant and set ``alpha=0``: the branch is still built and its loss still logged, but it gets
    no weight, so the two runs' curves are directly comparable.
    """
    from gem4d_lite.train.vocabulary import MAX_WORDS, world_vocabulary
    from gem4d_lite.train.world_model_job import (
        WorldModelConfig,
        WorldModelJob,
        depth_tokens,
    )

    torch.manual_seed(seed)
    config = WorldModelConfig(variant=variant, alpha=alpha, mask_ratio=mask_ratio, mid_block=mid_block,
                              hidden=hidden, depth=depth, vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                              num_frames=clips.rgb.shape[1] - 1, latent_size=clips.rgb.shape[2] // 4)
    targets = depth_tokens(clips.depth[:, 1:]) if variant == "dep" else None
    job = WorldModelJob(clips, vae, config, targets)
    optimizer = torch.optim.AdamW(job.module.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(seed)
    rows = []
    for step in range(steps):
        batch = job.batch(generator, batch_size, torch.device("cpu"))
        if step % every == 0 or step == steps - 1:
            rows.append({"step": step, **gradient_decomposition(job.module, batch)})
        loss, _ = job.module(batch)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(job.module.parameters(), 1.0)
        optimizer.step()
    return rows
