"""A generated depth video beside the estimator's depth of the same frames and the true depth.

For the ``tesseract`` baseline, which generates depth on the same tokens as RGB: what it offers AIDS
in place of the evaluation depth estimator (notebook 02b).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from gem4d_lite.metrics.depth import depth_metrics


def depth_rows_figure(frames: np.ndarray, rows: dict[str, np.ndarray], truth: np.ndarray, shown: list[int],
                      title: str = "") -> Figure:
    """frames: uint8 (F, H, W, 3) generated RGB; rows: name -> (F, H, W) meters; truth: (F, H, W) meters.

    One row of RGB, then one row per depth source with its AbsRel against the truth on frames 1..F-1,
    then the truth; every depth map on one colour scale (meters)."""
    names = [*rows, "true depth"]
    maps = {**rows, "true depth": truth}
    low, high = np.percentile(truth, [1, 99])
    fig = Figure(figsize=(1.6 * len(shown) + 0.8, 1.55 * (len(names) + 1)), layout="constrained")
    axes = fig.subplots(len(names) + 1, len(shown), squeeze=False)
    for j, f in enumerate(shown):
        axes[0, j].imshow(frames[f])
        axes[0, j].set_title(f"frame {f}", fontsize=8)
        for i, name in enumerate(names, start=1):
            image = axes[i, j].imshow(maps[name][f], vmin=low, vmax=high, cmap="viridis")
    for i, name in enumerate(names, start=1):
        label = name
        if name in rows:
            label += f"\nAbsRel {depth_metrics(rows[name][1:], truth[1:])['abs_rel']:.3f}"
        axes[i, 0].set_ylabel(label, fontsize=7)
    axes[0, 0].set_ylabel("generated RGB", fontsize=7)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(image, ax=axes[1:, -1], label="depth (m)", shrink=0.8)
    if title:
        fig.suptitle(title, fontsize=9)
    return fig
