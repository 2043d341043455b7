"""What the geometry loss does to the video backbone: the gradient decomposition of paper Eq. 8,
``grad L = grad L_vid + alpha (dL_geo/dm_t)(dm_t/dtheta)``. Called by notebook 02, its exercises and tests;
the linear probes of m_t are in :mod:`gem4d_lite.eval.probes`.

- :func:`gradient_decomposition`: for one batch, the backbone gradient of L_vid (appearance),
  alpha times the gradient that reaches the backbone THROUGH m_t from L_geo (geometry), their
  norms, their cosine, and the check that the joint gradient is their sum;
- :func:`backbone_gradients` / :func:`block_norms`: the per-parameter gradients of L_vid and of L
  and their norms per DiT block (for the exercise that computes the gradient through m_t by hand);
- :func:`short_run` / :func:`decomposition_rows`: a short joint training run from scratch (variant
  ``"dep"``: patchified depth as g_0, so no teacher is needed) that records the decomposition as it
  goes; :func:`warmed_objective`: the same objective after a few steps, and one fresh batch;
  :func:`describe_rows`: one paragraph of numbers about such a run.

The joint loss itself is :meth:`JointObjective.joint_loss`, the one the trainer minimizes.
"""

from __future__ import annotations

import numpy as np
import torch

from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.world_model_job import JointObjective, WorldModelJob, depth_tokens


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
    joint = torch.autograd.grad(objective.joint_loss(l_vid, l_geo), params, allow_unused=True)

    def flat(grads):
        return torch.cat([(g if g is not None else torch.zeros_like(p)).flatten() for g, p in zip(grads, params)])

    a, g, j = flat(appearance), objective.config.alpha * flat(through_m), flat(joint)
    return {
        "L_vid": l_vid.item(), "L_geo": l_geo.item(),
        "appearance_norm": a.norm().item(), "geometry_norm": g.norm().item(),
        "cosine": torch.nn.functional.cosine_similarity(a, g, dim=0).item(),
        "decomposition_error": ((a + g - j).norm() / j.norm().clamp_min(1e-12)).item(),
    }


def _fresh_job(clips, vae, variant: str, alpha: float, mask_ratio: float, mid_block: int, hidden: int, depth: int,
               seed: int) -> WorldModelJob:
    """A world-model job from scratch on ``clips`` (seeded), the geometry target patchified depth for "dep"."""
    torch.manual_seed(seed)
    config = WorldModelConfig(variant=variant, alpha=alpha, mask_ratio=mask_ratio, mid_block=mid_block,
                              hidden=hidden, depth=depth, vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                              num_frames=clips.rgb.shape[1] - 1, latent_size=clips.rgb.shape[2] // 4)
    targets = depth_tokens(clips.depth[:, 1:]) if variant == "dep" else None
    return WorldModelJob(clips, vae, config, targets)


def _adamw_step(objective: JointObjective, optimizer: torch.optim.Optimizer, batch: dict) -> None:
    loss, _ = objective(batch)
    optimizer.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(objective.parameters(), 1.0)
    optimizer.step()


def short_run(clips, vae, alpha: float = 1.0, mask_ratio: float = 0.25, mid_block: int = 2, steps: int = 40,
              variant: str = "dep", seed: int = 0, batch_size: int = 8, lr: float = 4e-4, hidden: int = 64,
              depth: int = 4, every: int = 5) -> list[dict]:
    """A short joint training run from scratch that records, every ``every`` steps, the losses and the
    Eq. 8 gradient decomposition (appearance vs geometry-induced norms and cosine).

    ``variant="dep"`` (depth tokens as g_0) needs no teacher. For an alpha = 0 baseline keep the
    variant and set ``alpha=0``: the branch is still built and its loss still logged, but it gets
    no weight, so the two runs' curves are directly comparable.
    """
    job = _fresh_job(clips, vae, variant, alpha, mask_ratio, mid_block, hidden, depth, seed)
    optimizer = torch.optim.AdamW(job.module.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(seed)
    rows = []
    for step in range(steps):
        batch = job.batch(generator, batch_size, torch.device("cpu"))
        if step % every == 0 or step == steps - 1:
            rows.append({"step": step, **gradient_decomposition(job.module, batch)})
        _adamw_step(job.module, optimizer, batch)
    return rows


def decomposition_rows(clips, vae, alpha: float = 1.0, mask_ratio: float = 0.25, mid_block: int = 2, steps: int = 20,
                       seed: int = 0, batch_size: int = 8, hidden: int = 64, depth: int = 4,
                       every: int | None = None) -> list[dict]:
    """Notebook 02's widget run: :func:`short_run` (variant "dep") with its arguments checked.

    Args:
        clips: training clips; vae: the frozen VAE.
        alpha: weight of L_geo; mask_ratio: fraction of masked geometry tokens; mid_block: the
            video DiT block (1..depth) whose output is m_t; steps: training steps.
        seed, batch_size, hidden, depth: the run (a video DiT of ``depth`` blocks, ``hidden`` wide).
        every: record the decomposition every ``every`` steps (default: about 10 points).

    Returns:
        short_run's rows, one per recorded step, with L_vid, L_geo, appearance_norm, geometry_norm
        (already multiplied by alpha), cosine, decomposition_error.
    """
    if not 1 <= int(mid_block) <= int(depth):
        raise ValueError(f"mid_block must lie in [1, depth={depth}], got {mid_block}")
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    every = every or max(1, int(steps) // 10)
    return short_run(clips, vae, alpha=float(alpha), mask_ratio=float(mask_ratio), mid_block=int(mid_block),
                     steps=int(steps), seed=seed, batch_size=batch_size, hidden=hidden, depth=depth, every=every)


def warmed_objective(clips, vae, alpha: float = 1.0, mask_ratio: float = 0.25, mid_block: int = 2,
                     steps: int = 10, seed: int = 0, batch_size: int = 8, hidden: int = 64, depth: int = 4,
                     lr: float = 4e-4):
    """The joint objective of :func:`decomposition_rows` ("dep", from scratch) after ``steps`` AdamW steps, and one
    fresh batch: (JointObjective, batch). Past step 0 the geometry DiT's zero-initialized output layer
    has moved, so L_geo depends on m_t and the geometry-induced gradient is non-zero (for alpha > 0)."""
    job = _fresh_job(clips, vae, "dep", float(alpha), float(mask_ratio), int(mid_block), hidden, depth, seed)
    optimizer = torch.optim.AdamW(job.module.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(int(steps)):
        _adamw_step(job.module, optimizer, job.batch(generator, batch_size, torch.device("cpu")))
    return job.module, job.batch(generator, batch_size, torch.device("cpu"))


def backbone_gradients(objective, batch: dict) -> dict[str, dict[str, torch.Tensor]]:
    """Per-parameter gradients of the video DiT (the backbone theta) on one batch.

    Returns {"appearance": name -> dL_vid/dtheta, "joint": name -> d(L_vid + alpha L_geo)/dtheta};
    a parameter that a loss does not reach gets an all-zero tensor. Their difference is the
    geometry-induced term of Eq. 8.
    """
    named = [(n, p) for n, p in objective.video.named_parameters() if p.requires_grad]
    params = [p for _, p in named]
    l_vid, m_t = objective.video_loss(batch)
    appearance = torch.autograd.grad(l_vid, params, retain_graph=True, allow_unused=True)
    l_geo = objective.geometry_loss(batch, m_t)
    joint = torch.autograd.grad(objective.joint_loss(l_vid, l_geo), params, allow_unused=True)

    def by_name(grads):
        return {n: (g if g is not None else torch.zeros_like(p)).detach() for (n, p), g in zip(named, grads)}

    return {"appearance": by_name(appearance), "joint": by_name(joint)}


def block_norms(gradients: dict[str, torch.Tensor], depth: int) -> np.ndarray:
    """L2 norm of the gradient of each DiT block ``blocks.{i}`` (i = 0..depth-1), as (depth,)."""
    out = np.zeros(depth)
    for name, g in gradients.items():
        if name.startswith("blocks."):
            i = int(name.split(".")[1])
            out[i] = np.hypot(out[i], float(g.norm()))
    return out


def check_rows(rows: list[dict]) -> None:
    """ValueError unless ``rows`` are :func:`short_run`'s (not empty, with every field)."""
    keys = ("step", "L_vid", "L_geo", "appearance_norm", "geometry_norm", "cosine", "decomposition_error")
    if not rows:
        raise ValueError("rows is empty: short_run recorded nothing")
    missing = [k for k in keys if k not in rows[0]]
    if missing:
        raise ValueError(f"rows lack the fields {missing} (expected the rows of analysis.short_run)")


def describe_rows(rows: list[dict]) -> str:
    """One paragraph of numbers about a run's rows (computed, so it says what the run measured)."""
    check_rows(rows)
    first, last = rows[0], rows[-1]
    ratio = np.array([r["geometry_norm"] / max(r["appearance_norm"], 1e-12) for r in rows])
    errors = np.array([r["decomposition_error"] for r in rows])
    return (f"L_vid {first['L_vid']:.3f} -> {last['L_vid']:.3f}, L_geo {first['L_geo']:.3f} -> {last['L_geo']:.3f} "
            f"(steps {first['step']} -> {last['step']}); geometry / appearance gradient norm "
            f"{ratio[0]:.3f} at step {first['step']}, {ratio[-1]:.3f} at step {last['step']} (max {ratio.max():.3f}); "
            f"cosine at the last step {last['cosine']:+.3f}; decomposition error at most {errors.max():.1e}")
