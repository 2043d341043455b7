"""Notebook 02's panels: pure functions behind its widgets and figures (dual flow matching).

- :func:`update` runs :func:`gem4d_lite.train.analysis.short_run` (a short joint training run from
  scratch, variant ``"dep"``: patchified depth as the geometry latent g_0, so no teacher is needed)
  and draws its rows with :func:`decomposition_figure`: L_vid and L_geo, the norms of the
  appearance and the geometry-induced backbone gradients of paper Eq. 8, their cosine, and the
  relative error of ``grad L = grad L_vid + alpha (dL_geo/dm_t)(dm_t/dtheta)`` against the joint
  gradient (float32 round-off, ~1e-7). The widget and the tests call it directly.
- :func:`warmed_objective` / :func:`backbone_gradients`: the same joint objective after a few
  training steps, one batch, and the per-parameter backbone gradients of L_vid and of L (for the
  exercise that computes the gradient through m_t by hand).
- :func:`toy_figure`, :func:`vae_reconstructions` / :func:`reconstruction_figure`,
  :func:`probe_figure` / :func:`probe_sentence`, :func:`rollout_figure`, :func:`best_time`: the
  other figures and numbers of the notebook.

Figures are built on ``matplotlib.figure.Figure`` (no pyplot), so they work headless; in a
notebook a returned Figure displays itself. Nothing here defines the method: the objective,
the losses and the samplers come from ``gem4d_lite.train`` and ``gem4d_lite.flow``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch
from matplotlib.figure import Figure

from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images, to_uint8_images
from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.metrics.video import psnr
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.analysis import short_run
from gem4d_lite.train.world_model_job import WorldModelJob, depth_tokens

APPEARANCE_COLOR, GEOMETRY_COLOR = "#006eb8", "#c2185b"  # the paper's Eq. 8 boxes: NavyBlue, WildStrawberry
ZERO_FLOOR = 1e-12  # where an exact 0 is drawn on a log axis
PANEL_TITLES = ("losses", "backbone gradient norms (Eq. 8)", "cosine(appearance, geometry)",
                "decomposition error")
PROBE_TARGETS = {"inverse_depth": "inverse depth", "camera_motion_u": "camera motion (u)",
                 "moving_fraction": "moving fraction"}


# ----------------------------------------------------------------------------------------------
# flow matching on a 2D toy
# ----------------------------------------------------------------------------------------------

def _numpy(x) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def toy_figure(data, samples: dict, point_size: float = 3.0) -> Figure:
    """Scatter of the 2D data (gray, in every panel) and of each named sample set (one panel each).

    data: (N, 2); samples: label -> (M, 2) (tensors or arrays). Each panel's title gives the
    sample mean and std per axis.
    """
    data = _numpy(data)
    if data.ndim != 2 or data.shape[1] != 2:
        raise ValueError(f"data must have shape (N, 2), got {data.shape}")
    fig = Figure(figsize=(3.0 * (len(samples) + 1), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(samples) + 1, sharex=True, sharey=True))
    lo, hi = data.min(0) - 1.0, data.max(0) + 1.0
    axes[0].scatter(data[:, 0], data[:, 1], s=point_size, c="0.4", linewidths=0)
    axes[0].set_title("data", fontsize=9)
    for ax, (label, x) in zip(axes[1:], samples.items()):
        x = _numpy(x)
        if x.ndim != 2 or x.shape[1] != 2:
            raise ValueError(f"samples[{label!r}] must have shape (M, 2), got {x.shape}")
        ax.scatter(data[:, 0], data[:, 1], s=point_size, c="0.8", linewidths=0)
        ax.scatter(x[:, 0], x[:, 1], s=point_size, c="#d95f02", linewidths=0)
        mean, std = x.mean(0), x.std(0)
        ax.set_title(f"{label}\nmean ({mean[0]:.2f}, {mean[1]:.2f}) std ({std[0]:.2f}, {std[1]:.2f})", fontsize=8)
    for ax in axes:
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
    return fig


# ----------------------------------------------------------------------------------------------
# the VAE
# ----------------------------------------------------------------------------------------------

@torch.no_grad()
def vae_reconstructions(vae, frames: np.ndarray, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """VAE reconstructions of uint8 frames (N, H, W, 3) and their PSNR in dB (N,), uint8 range.

    The posterior mean is decoded (what the world model's latents are made of).
    """
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be uint8 (N, H, W, 3), got {frames.dtype} {frames.shape}")
    vae.eval()
    recon = np.concatenate([to_uint8_images(vae.decode(vae.encode(to_model_images(frames[i:i + batch]))))
                            for i in range(0, len(frames), batch)])
    values = np.array([psnr(r.astype(np.float64), f.astype(np.float64), data_range=255.0)
                       for r, f in zip(recon, frames)])
    return recon, values


def reconstruction_figure(frames: np.ndarray, recon: np.ndarray, psnr_db: np.ndarray) -> Figure:
    """Two rows: the frames and their reconstructions, each reconstruction titled with its PSNR."""
    n = len(frames)
    if not len(recon) == len(psnr_db) == n:
        raise ValueError(f"frames, recon and psnr_db must have the same length, got {n}, {len(recon)}, {len(psnr_db)}")
    fig = Figure(figsize=(1.7 * n, 3.8), layout="constrained")
    axes = np.asarray(fig.subplots(2, n, squeeze=False))
    for i in range(n):
        axes[0, i].imshow(frames[i], interpolation="nearest")
        axes[1, i].imshow(recon[i], interpolation="nearest")
        axes[1, i].set_title(f"{psnr_db[i]:.1f} dB", fontsize=8)
        for ax in axes[:, i]:
            ax.set_xticks([])
            ax.set_yticks([])
    axes[0, 0].set_ylabel("frame", fontsize=9)
    axes[1, 0].set_ylabel("VAE", fontsize=9)
    return fig


# ----------------------------------------------------------------------------------------------
# the widget: a short joint run and the gradient decomposition of Eq. 8
# ----------------------------------------------------------------------------------------------

def _check_rows(rows: list[dict]) -> None:
    keys = ("step", "L_vid", "L_geo", "appearance_norm", "geometry_norm", "cosine", "decomposition_error")
    if not rows:
        raise ValueError("rows is empty: short_run recorded nothing")
    missing = [k for k in keys if k not in rows[0]]
    if missing:
        raise ValueError(f"rows lack the fields {missing} (expected the rows of analysis.short_run)")


def decomposition_figure(rows: list[dict], title: str = "") -> Figure:
    """Four panels over training steps: L_vid and L_geo; the appearance and the (alpha-weighted)
    geometry-induced backbone gradient norms; their cosine; the decomposition error (log axis, an
    exact 0 drawn at :data:`ZERO_FLOOR`)."""
    _check_rows(rows)
    step = np.array([r["step"] for r in rows])
    col = {k: np.array([r[k] for r in rows], dtype=np.float64) for k in rows[0] if k != "step"}
    fig = Figure(figsize=(13.0, 3.1), layout="constrained")
    ax_loss, ax_norm, ax_cos, ax_err = fig.subplots(1, 4)
    ax_loss.plot(step, col["L_vid"], "o-", color=APPEARANCE_COLOR, label="L_vid", ms=3)
    ax_loss.plot(step, col["L_geo"], "s-", color=GEOMETRY_COLOR, label="L_geo", ms=3)
    ax_loss.set_ylabel("flow-matching MSE")
    ax_norm.plot(step, col["appearance_norm"], "o-", color=APPEARANCE_COLOR, ms=3,
                 label=r"appearance $\|\nabla_\theta L_{vid}\|$")
    ax_norm.plot(step, col["geometry_norm"], "s-", color=GEOMETRY_COLOR, ms=3,
                 label=r"geometry $\alpha\|\partial L_{geo}/\partial m_t \cdot \partial m_t/\partial\theta\|$")
    ax_norm.set_ylabel("L2 norm over backbone parameters")
    ax_cos.axhline(0.0, color="0.7", lw=0.8)
    ax_cos.plot(step, col["cosine"], "o-", color="0.2", ms=3)
    ax_cos.set_ylim(-1.05, 1.05)
    ax_cos.set_ylabel("cosine")
    ax_err.semilogy(step, np.maximum(col["decomposition_error"], ZERO_FLOOR), "o-", color="0.2", ms=3)
    ax_err.set_ylim(ZERO_FLOOR / 3, 1.0)
    ax_err.set_ylabel(r"$\|a + g - \nabla_\theta L\| / \|\nabla_\theta L\|$")
    for ax, name in zip((ax_loss, ax_norm, ax_cos, ax_err), PANEL_TITLES):
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("training step")
    ax_loss.legend(fontsize=7)
    ax_norm.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig


def update(clips: Clips, vae, alpha: float = 1.0, mask_ratio: float = 0.25, mid_block: int = 2, steps: int = 20,
           seed: int = 0, batch_size: int = 8, hidden: int = 64, depth: int = 4,
           every: int | None = None) -> tuple[Figure, list[dict]]:
    """A short joint run from scratch (``analysis.short_run``, variant "dep") and its figure.

    Args:
        clips: training clips; vae: the frozen VAE.
        alpha: weight of L_geo; mask_ratio: fraction of masked geometry tokens; mid_block: the
            video DiT block (1..depth) whose output is m_t; steps: training steps.
        seed, batch_size, hidden, depth: the run (a video DiT of ``depth`` blocks, ``hidden`` wide).
        every: record the decomposition every ``every`` steps (default: about 10 points).

    Returns:
        (figure, rows): rows are short_run's, one per recorded step, with L_vid, L_geo,
        appearance_norm, geometry_norm (already multiplied by alpha), cosine, decomposition_error.
    """
    if not 1 <= int(mid_block) <= int(depth):
        raise ValueError(f"mid_block must lie in [1, depth={depth}], got {mid_block}")
    if int(steps) < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    every = every or max(1, int(steps) // 10)
    rows = short_run(clips, vae, alpha=float(alpha), mask_ratio=float(mask_ratio), mid_block=int(mid_block),
                     steps=int(steps), seed=seed, batch_size=batch_size, hidden=hidden, depth=depth, every=every)
    title = (f"alpha = {alpha:g}, mask ratio = {mask_ratio:g}, m_t after block {mid_block} of {depth}, "
             f"{steps} steps from scratch (variant 'dep')")
    return decomposition_figure(rows, title), rows


def describe(rows: list[dict]) -> str:
    """One paragraph of numbers about a run's rows (computed, so it says what the run measured)."""
    _check_rows(rows)
    first, last = rows[0], rows[-1]
    ratio = np.array([r["geometry_norm"] / max(r["appearance_norm"], 1e-12) for r in rows])
    errors = np.array([r["decomposition_error"] for r in rows])
    return (f"L_vid {first['L_vid']:.3f} -> {last['L_vid']:.3f}, L_geo {first['L_geo']:.3f} -> {last['L_geo']:.3f} "
            f"(steps {first['step']} -> {last['step']}); geometry / appearance gradient norm "
            f"{ratio[0]:.3f} at step {first['step']}, {ratio[-1]:.3f} at step {last['step']} (max {ratio.max():.3f}); "
            f"cosine at the last step {last['cosine']:+.3f}; decomposition error at most {errors.max():.1e}")


def warmed_objective(clips: Clips, vae, alpha: float = 1.0, mask_ratio: float = 0.25, mid_block: int = 2,
                     steps: int = 10, seed: int = 0, batch_size: int = 8, hidden: int = 64, depth: int = 4,
                     lr: float = 4e-4):
    """The joint objective of :func:`update` ("dep", from scratch) after ``steps`` AdamW steps, and one
    fresh batch: (JointObjective, batch). Past step 0 the geometry DiT's zero-initialized output layer
    has moved, so L_geo depends on m_t and the geometry-induced gradient is non-zero (for alpha > 0)."""
    torch.manual_seed(seed)
    config = WorldModelConfig(variant="dep", alpha=float(alpha), mask_ratio=float(mask_ratio), mid_block=int(mid_block),
                              hidden=hidden, depth=depth, vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                              num_frames=clips.rgb.shape[1] - 1, latent_size=clips.rgb.shape[2] // 4)
    job = WorldModelJob(clips, vae, config, depth_tokens(clips.depth[:, 1:]))
    optimizer = torch.optim.AdamW(job.module.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(int(steps)):
        loss, _ = job.module(job.batch(generator, batch_size, torch.device("cpu")))
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(job.module.parameters(), 1.0)
        optimizer.step()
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
    joint = torch.autograd.grad(l_vid + objective.config.alpha * l_geo, params, allow_unused=True)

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


# ----------------------------------------------------------------------------------------------
# linear probes of m_t
# ----------------------------------------------------------------------------------------------

def probe_figure(reports: dict[str, dict[str, float]]) -> Figure:
    """Grouped bars: the held-out probe R^2 of each target (``eval.probes.probe_report``) for each model."""
    if not reports:
        raise ValueError("reports is empty")
    fig = Figure(figsize=(8.5, 3.2), layout="constrained")
    ax = fig.subplots()
    names = list(PROBE_TARGETS)
    width = 0.8 / len(reports)
    x = np.arange(len(names))
    for k, (label, report) in enumerate(reports.items()):
        values = [report[n] for n in names]
        bars = ax.bar(x + (k - (len(reports) - 1) / 2) * width, values, width, label=label)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xticks(x, [PROBE_TARGETS[n] for n in names])
    ax.set_ylabel(r"held-out $R^2$ (linear probe on $m_t$)")
    ax.set_ylim(min(0.0, min(min(r.values()) for r in reports.values()) - 0.05), 1.05)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def probe_sentence(reports: dict[str, dict[str, float]], baseline: str, other: str, tolerance: float = 0.02) -> str:
    """A sentence per target comparing ``other``'s R^2 with ``baseline``'s, worded from the numbers."""
    parts = []
    for name, label in PROBE_TARGETS.items():
        a, b = reports[baseline][name], reports[other][name]
        verdict = ("about the same as" if abs(b - a) <= tolerance else "higher than" if b > a else "lower than")
        parts.append(f"{label}: {other} {b:.2f} is {verdict} {baseline} {a:.2f}")
    return "; ".join(parts) + f" (differences within {tolerance} called 'about the same')."


# ----------------------------------------------------------------------------------------------
# rollouts and timing
# ----------------------------------------------------------------------------------------------

def rollout_figure(truth: np.ndarray, generated: dict[str, np.ndarray], instructions, clip_indices,
                   psnr_db: dict[str, np.ndarray] | None = None, panel_inches: float = 1.05,
                   fontsize: float = 9.0) -> Figure:
    """For each clip in ``clip_indices``: a block of rows (truth, then each model) x frames.

    truth: uint8 (N, F, H, W, 3); generated: label -> uint8 (N, F, H, W, 3) (frame 0 is the true I_0);
    instructions: (N,) str; psnr_db: optional label -> (N,) PSNR, written in the row labels.
    """
    truth = np.asarray(truth)
    for label, frames in generated.items():
        if frames.shape != truth.shape:
            raise ValueError(f"generated[{label!r}] has shape {frames.shape}, truth {truth.shape}")
    clip_indices = list(clip_indices)
    rows = ["truth", *generated]
    frames_per_clip = truth.shape[1]
    fig = Figure(figsize=(panel_inches * frames_per_clip + 1.8,
                          (panel_inches * len(rows) + 0.35) * len(clip_indices)), layout="constrained")
    subfigs = np.atleast_1d(fig.subfigures(len(clip_indices), 1))
    for sub, i in zip(subfigs, clip_indices):
        axes = np.asarray(sub.subplots(len(rows), frames_per_clip, squeeze=False))
        for r, label in enumerate(rows):
            clip = truth[i] if label == "truth" else generated[label][i]
            for f in range(frames_per_clip):
                ax = axes[r, f]
                ax.imshow(clip[f], interpolation="nearest")
                ax.set_xticks([])
                ax.set_yticks([])
                if r == 0:
                    ax.set_title(f"frame {f}", fontsize=fontsize)
            text = label if label == "truth" or psnr_db is None else f"{label}\n{psnr_db[label][i]:.1f} dB"
            axes[r, 0].set_ylabel(text.replace(" (", "\n("), fontsize=fontsize)
        sub.suptitle(f"clip {i}: {instructions[i]}", fontsize=fontsize + 1)
    return fig


def best_time(fn: Callable[[], object], repeats: int = 3) -> tuple[float, object]:
    """(fastest wall time in seconds over ``repeats`` calls, the last call's result)."""
    best, result = float("inf"), None
    for _ in range(max(1, int(repeats))):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result
