"""Figures of the loss lab (`eval.loss_lab`): predicted against true tracks, and the sweep at a glance."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

TRUE_COLOR, PIXEL_COLOR, PREDICTED_COLOR = "#00a99a", "white", "#ff8c00"
SCATTER_COLORS = ("#ff8c00", "tab:purple", "tab:red", "tab:blue")


def tracks_figure(first_frames: np.ndarray, true_tracks: np.ndarray, pixel_tracks: np.ndarray,
                  predicted: dict[str, np.ndarray], visible: np.ndarray, title: str = "") -> Figure:
    """One panel per clip: frame 0 (grey levels) with each track's path over the frames.

    first_frames (C, H, W) in [0, 1]; true_tracks / pixel_tracks (C, F, P, 2) px (B, the physical motion;
    A, what the pixels allow); predicted: label -> (C, F, P, 2) px; visible (C, F, P). Solid teal: true;
    dotted white: the pixel-equivalent A; orange (one line style per label): predicted from m_t. The last
    panel plots, for every track of these clips, the hidden part of its last-frame displacement (along the
    stripes, where B and A differ) predicted against true: on the diagonal, the correspondence is B's; on
    the zero line, it is A's (what the pixels allow).
    """
    clips = len(first_frames)
    fig = Figure(figsize=(4.0 * (clips + 1) + 1.0, 4.0), layout="constrained")
    all_axes = np.atleast_1d(fig.subplots(1, clips + 1))
    axes, scatter = all_axes[:clips], all_axes[clips]
    styles = ["-", "--", ":", "-."]
    for c, ax in enumerate(axes):
        ax.imshow(first_frames[c], cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        seen = visible[c].all(0)
        for k in np.nonzero(seen)[0]:
            ax.plot(true_tracks[c, :, k, 0], true_tracks[c, :, k, 1], color=TRUE_COLOR, lw=2.0)
            ax.plot(pixel_tracks[c, :, k, 0], pixel_tracks[c, :, k, 1], color=PIXEL_COLOR, lw=1.0, ls=":")
            for (label, tracks), style in zip(predicted.items(), styles):
                ax.plot(tracks[c, :, k, 0], tracks[c, :, k, 1], color=PREDICTED_COLOR, lw=1.2, ls=style)
        ax.scatter(true_tracks[c, -1, seen, 0], true_tracks[c, -1, seen, 1], s=10, color=TRUE_COLOR, zorder=3)
        ax.set_xlim(-0.5, first_frames.shape[2] - 0.5)
        ax.set_ylim(first_frames.shape[1] - 0.5, -0.5)
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
        ax.set_title(f"test clip {c}: frame 0 and the paths to frame {true_tracks.shape[1] - 1}", fontsize=9)
    markers = ["o", "^", "s", "v"]
    for (label, tracks), marker, color in zip(predicted.items(), markers, SCATTER_COLORS):
        truth_along, predicted_along = [], []
        for c in range(clips):
            seen = visible[c].all(0)
            gap = (true_tracks[c, -1] - pixel_tracks[c, -1])[seen].mean(0)
            along = gap / max(np.linalg.norm(gap), 1e-9)
            truth_along.append((true_tracks[c, -1, seen] - true_tracks[c, 0, seen]) @ along)
            predicted_along.append((tracks[c, -1, seen] - tracks[c, 0, seen]) @ along)
        scatter.scatter(np.concatenate(truth_along), np.concatenate(predicted_along), s=12, marker=marker,
                        color=color, alpha=0.7, label=f"from m_t: {label}")
    if predicted:
        low, high = scatter.get_xlim()
        scatter.plot([low, high], [low, high], color=TRUE_COLOR, lw=1.5, label="= true (B)")
        scatter.axhline(0, color="0.4", ls=":", lw=1.2, label="= pixel-equivalent (A)")
        scatter.legend(fontsize=7)
    scatter.set_xlabel("true along-stripe displacement, last frame (px)")
    scatter.set_ylabel("predicted along-stripe displacement (px)")
    scatter.set_title("the hidden part of the motion", fontsize=9)
    handles = [axes[0].plot([], [], color=TRUE_COLOR, lw=2, label="true (B: the floor moves along x)")[0],
               axes[0].plot([], [], color="0.5", lw=1, ls=":", label="pixel-equivalent (A: across the stripes)")[0]]
    handles += [axes[0].plot([], [], color=PREDICTED_COLOR, ls=style, label=f"from m_t: {label}")[0]
                for label, style in zip(predicted, styles)]
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def gradient_figure(rows: list[dict], title: str = "") -> Figure:
    """Backbone gradient norms per step: appearance (dL_vid/dtheta) and geometry-induced (alpha dL_geo/dtheta)."""
    fig = Figure(figsize=(5.0, 2.8), layout="constrained")
    ax = fig.subplots()
    steps = [r["step"] for r in rows]
    ax.plot(steps, [r["appearance_norm"] for r in rows], "o-", label="appearance |dL_vid/dθ|")
    ax.plot(steps, [r["geometry_norm"] for r in rows], "o-", label="geometry-induced |α dL_geo/dθ|")
    ax.set_xlabel("training step")
    ax.set_ylabel("gradient norm (backbone)")
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def sweep_figure(cache: dict, key) -> Figure:
    """Three panels from the cached sweep: tracking error against alpha (one line per mask ratio, m_t after
    block 2), against the m_t block (alpha 1), and the controls (what the geometry head reads).

    ``key(alpha=, mask_ratio=, mid_block=, geometry_reads=, seed=)`` -> the cache's key.
    """
    settings = cache["settings"]
    get = lambda **kw: settings.get(key(**kw))
    fig = Figure(figsize=(12.0, 3.2), layout="constrained")
    by_alpha, by_block, controls = fig.subplots(1, 3)
    alphas = (0.0, 1.0, 4.0)
    reference = get(alpha=0.0, mask_ratio=0.5, mid_block=2, geometry_reads="m_t", seed=0)
    for ax in (by_alpha, by_block):
        ax.axhline(reference["zero_motion_error_px"], color="0.5", ls="--", lw=1, label="zero motion")
        ax.axhline(reference["pixel_equivalent_error_px"], color="0.3", ls=":", lw=1, label="pixel-equivalent A")
    for mask in (0.0, 0.5, 1.0):
        values = [get(alpha=a, mask_ratio=mask, mid_block=2, geometry_reads="m_t", seed=0)["tracking_error_px"]
                  for a in alphas]
        by_alpha.plot(alphas, values, "o-", label=f"mask ratio {mask:g}")
    by_alpha.set_xlabel("α (weight of L_geo)")
    by_alpha.set_ylabel("tracking error from m_t (px)")
    by_alpha.set_title("α, m_t after block 2", fontsize=9)
    by_alpha.legend(fontsize=7)
    blocks = (1, 2, 4)
    for alpha, mask in ((0.0, 0.5), (1.0, 0.5), (1.0, 1.0)):
        values = [get(alpha=alpha, mask_ratio=mask, mid_block=b, geometry_reads="m_t", seed=0)["tracking_error_px"]
                  for b in blocks]
        by_block.plot(blocks, values, "o-", label=f"α = {alpha:g}, mask {mask:g}")
    by_block.set_xticks(blocks)
    by_block.set_xlabel("m_t = output of block (of 4)")
    by_block.set_ylabel("tracking error from m_t (px)")
    by_block.set_title("the m_t block", fontsize=9)
    by_block.legend(fontsize=7)
    reads = ("m_t", "m_t + noisy frames", "m_t + pixels")
    x = np.arange(len(reads))
    twin = controls.twinx()
    for offset, mask in ((-0.2, 0.5), (0.2, 1.0)):
        results = [get(alpha=1.0, mask_ratio=mask, mid_block=2, geometry_reads=r, seed=0) for r in reads]
        bars = controls.bar(x + offset, [r["geometry_gradient_late"] for r in results], 0.38, alpha=0.8,
                            label=f"geometry-induced gradient, mask {mask:g}")
        twin.plot(x + offset, [r["tracking_error_px"] for r in results], "kD" if mask == 1.0 else "ks", ms=6,
                  label=f"tracking error, mask {mask:g}")
        controls.bar_label(bars, fmt="%.2f", fontsize=7)
    controls.set_ylabel("backbone gradient norm (2nd half)")
    twin.set_ylabel("tracking error from m_t (px)")
    twin.set_ylim(0, None)
    controls.set_xticks(x, ["m_t only\n(paper)", "+ noisy\nframes", "+ clean\npixels"], fontsize=8)
    controls.set_title("what the geometry head reads (α 1, block 2)", fontsize=9)
    controls.legend(handles=controls.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0],
                    fontsize=6, loc="lower right")
    return fig
