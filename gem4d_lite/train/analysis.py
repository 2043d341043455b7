"""What the geometry loss does to the video backbone: gradient decomposition (paper Eq. 8).
Called by notebook 02's widgets and by tests; the linear probes of m_t are in :mod:`gem4d_lite.eval.probes`.

- :func:`gradient_decomposition`: for one batch, the backbone gradient of L_vid (appearance),
  alpha times the gradient that reaches the backbone THROUGH m_t from L_geo (geometry), their
  norms, their cosine, and the check that the joint gradient is their sum.
- :func:`short_run`: a short joint training run that records the decomposition as it goes.
"""

from __future__ import annotations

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


def short_run(clips, vae, alpha: float = 1.0, mask_ratio: float = 0.25, mid_block: int = 2, steps: int = 40,
              variant: str = "dep", seed: int = 0, batch_size: int = 8, lr: float = 4e-4, hidden: int = 64,
              depth: int = 4, every: int = 5) -> list[dict]:
    """A short joint training run from scratch that records, every ``every`` steps, the losses and the
    Eq. 8 gradient decomposition (appearance vs geometry-induced norms and cosine).

    ``variant="dep"`` (depth tokens as g_0) needs no teacher. For an alpha = 0 baseline keep the
    variant and set ``alpha=0``: the branch is still built and its loss still logged, but it gets
    no weight, so the two runs' curves are directly comparable.
    """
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
