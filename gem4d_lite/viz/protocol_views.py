"""Figures of the evaluation protocol: rollouts with their point tracks, ground truth beside.

:func:`tracked_rollouts` runs the protocol's tracker on each generated clip from the true
frame-0 query points (exactly what the tracking grade does); :func:`tracks_figure` draws every
row (truth with its exact tracks, then each model with the tracker's output on its frames) so
that a learner sees where delta_avg comes from: a point that drifts off its true position in a
generated clip is a point the metric counts as missed.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gem4d_lite.aids.point_tracker import track_points
from gem4d_lite.eval.competence import first_frame_queries
from gem4d_lite.viz.plots import track_colors


def tracked_rollouts(generated: dict[str, np.ndarray], tracks: np.ndarray, visible: np.ndarray) -> dict:
    """label -> (tracks (F, M, 2), visible (F, M)) of the tracker on one clip per label.

    generated: label -> uint8 (F, H, W, 3); tracks (F, P, 2) / visible (F, P): the exact tracks of
    the clip. Queries are the true frame-0 positions of the M points visible in frame 0; the
    exact tracks are returned under "truth" for those same M points.
    """
    queries, keep = first_frame_queries(tracks, visible)
    out = {"truth": (tracks[:, keep], visible[:, keep])}
    for label, frames in generated.items():
        predicted = track_points(frames, queries)
        out[label] = (predicted.tracks, predicted.visible)
    return out


def tracks_figure(truth: np.ndarray, generated: dict[str, np.ndarray], tracked: dict, moving: np.ndarray,
                  title: str = "", frames: list[int] | None = None, panel_inches: float = 1.3) -> Figure:
    """Rows: truth, then each label of ``generated``; columns: ``frames`` (default all).

    truth: uint8 (F, H, W, 3); generated: label -> uint8 (F, H, W, 3); tracked: from
    :func:`tracked_rollouts`; moving: (M,) bool for the tracked points (drawn larger, with a
    white edge). Only points marked visible are drawn.
    """
    frames = list(range(truth.shape[0])) if frames is None else list(frames)
    rows = ["truth", *generated]
    missing = [r for r in rows if r not in tracked]
    if missing:
        raise ValueError(f"no tracks for rows {missing}")
    num_points = tracked["truth"][0].shape[1]
    if moving.shape != (num_points,):
        raise ValueError(f"moving must have shape ({num_points},), got {moving.shape}")
    colors = track_colors(num_points) / 255.0
    fig = Figure(figsize=(panel_inches * len(frames) + 0.8, panel_inches * len(rows) + 0.4), layout="constrained")
    axes = np.asarray(fig.subplots(len(rows), len(frames), squeeze=False))
    for r, label in enumerate(rows):
        clip = truth if label == "truth" else generated[label]
        uv, vis = tracked[label]
        for c, f in enumerate(frames):
            ax = axes[r, c]
            ax.imshow(clip[f], interpolation="nearest")
            shown = vis[f] & ~moving
            ax.scatter(uv[f, shown, 0], uv[f, shown, 1], s=3, c=colors[shown], linewidths=0)
            shown = vis[f] & moving
            ax.scatter(uv[f, shown, 0], uv[f, shown, 1], s=12, c=colors[shown], edgecolors="white", linewidths=0.5)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"frame {f}", fontsize=7)
        axes[r, 0].set_ylabel(label, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig
