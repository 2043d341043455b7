"""Notebook 02's figures (dual flow matching): drawing only; the numbers come from elsewhere.

- :func:`decomposition_figure` draws the rows of ``train.analysis.decomposition_rows`` (a short joint
  run from scratch): L_vid and L_geo, the norms of the appearance and the geometry-induced backbone
  gradients of paper Eq. 8, their cosine, and the relative error of
  ``grad L = grad L_vid + alpha (dL_geo/dm_t)(dm_t/dtheta)`` against the joint gradient (float32
  round-off, ~1e-7); :func:`run_title` is its title;
- :func:`toy_figure`, :func:`reconstruction_figure` (of ``eval.vae_reconstruction``),
  :func:`probe_figure` (of ``eval.probes.probe_report``) and :func:`rollout_figure`: the other figures.

Figures are built on ``matplotlib.figure.Figure`` (no pyplot), so they work headless; in a
notebook a returned Figure displays itself. Nothing here defines the method or runs it: the objective,
its gradients and the short runs are ``gem4d_lite.train.analysis``, the probes ``gem4d_lite.eval.probes``.
"""

from __future__ import annotations

import numpy as np
import torch
from matplotlib.figure import Figure

from gem4d_lite.eval.probes import PROBE_LABELS
from gem4d_lite.train.analysis import check_rows

APPEARANCE_COLOR, GEOMETRY_COLOR = "#006eb8", "#c2185b"  # the paper's Eq. 8 boxes: NavyBlue, WildStrawberry
ZERO_FLOOR = 1e-12  # where an exact 0 is drawn on a log axis
PANEL_TITLES = ("losses", "backbone gradient norms (Eq. 8)", "cosine(appearance, geometry)",
                "decomposition error")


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
# the widget's figure: a short joint run and the gradient decomposition of Eq. 8
# ----------------------------------------------------------------------------------------------

def decomposition_figure(rows: list[dict], title: str = "") -> Figure:
    """Four panels over training steps: L_vid and L_geo; the appearance and the (alpha-weighted)
    geometry-induced backbone gradient norms; their cosine; the decomposition error (log axis, an
    exact 0 drawn at :data:`ZERO_FLOOR`)."""
    check_rows(rows)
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


def run_title(alpha: float, mask_ratio: float, mid_block: int, depth: int, steps: int) -> str:
    """The title of a :func:`decomposition_figure` of ``analysis.decomposition_rows(...)``."""
    return (f"alpha = {alpha:g}, mask ratio = {mask_ratio:g}, m_t after block {mid_block} of {depth}, "
            f"{steps} steps from scratch (variant 'dep')")


# ----------------------------------------------------------------------------------------------
# linear probes of m_t
# ----------------------------------------------------------------------------------------------

def probe_figure(reports: dict[str, dict[str, float]]) -> Figure:
    """Grouped bars: the held-out probe R^2 of each target (``eval.probes.probe_report``) for each model."""
    if not reports:
        raise ValueError("reports is empty")
    fig = Figure(figsize=(8.5, 3.2), layout="constrained")
    ax = fig.subplots()
    names = list(PROBE_LABELS)
    width = 0.8 / len(reports)
    x = np.arange(len(names))
    for k, (label, report) in enumerate(reports.items()):
        values = [report[n] for n in names]
        bars = ax.bar(x + (k - (len(reports) - 1) / 2) * width, values, width, label=label)
        ax.bar_label(bars, fmt="%.2f", fontsize=7)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xticks(x, [PROBE_LABELS[n] for n in names])
    ax.set_ylabel(r"held-out $R^2$ (linear probe on $m_t$)")
    ax.set_ylim(min(0.0, min(min(r.values()) for r in reports.values()) - 0.05), 1.05)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


# ----------------------------------------------------------------------------------------------
# rollouts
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
