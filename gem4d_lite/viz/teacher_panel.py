"""Figures of the geometry teachers' readout beside the truth (computed by `eval.teacher_view`)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure


def teacher_figure(rgb: np.ndarray, truth: dict, readouts: dict[str, dict], frames=(0, 4, 8)) -> Figure:
    """Rows: the clip, the truth, then each teacher; columns: depth at ``frames``, the motion mask at ``frames``.

    rgb: uint8 (F, H, W, 3); truth: {"depth" (F, H, W) m, "moving" (F, H, W) bool}; readouts: label ->
    `teacher_readout`. Depth shares one colour scale in meters; the motion mask is a probability.
    """
    frames = list(frames)
    rows = ["truth", *readouts]
    fig = Figure(figsize=(1.45 * 2 * len(frames) + 1.6, 1.5 * (len(rows) + 1) + 0.4), layout="constrained")
    axes = fig.subplots(len(rows) + 1, 2 * len(frames), squeeze=False)
    low = float(np.percentile(truth["depth"], 1))
    high = float(np.percentile(truth["depth"], 95))
    for c, f in enumerate(frames):
        axes[0, c].imshow(rgb[f], interpolation="nearest")
        axes[0, c].set_title(f"depth, frame {f}", fontsize=8)
        axes[0, len(frames) + c].imshow(rgb[f], interpolation="nearest")
        axes[0, len(frames) + c].set_title(f"moving, frame {f}", fontsize=8)
    depth_image = motion_image = None
    for r, label in enumerate(rows, start=1):
        depth = truth["depth"] if label == "truth" else readouts[label]["depth"]
        motion = truth["moving"].astype(float) if label == "truth" else readouts[label]["motion"]
        for c, f in enumerate(frames):
            depth_image = axes[r, c].imshow(depth[f], cmap="viridis", vmin=low, vmax=high, interpolation="nearest")
            motion_image = axes[r, len(frames) + c].imshow(motion[f], cmap="magma", vmin=0, vmax=1,
                                                            interpolation="nearest")
        axes[r, 0].set_ylabel(label, fontsize=9)
    axes[0, 0].set_ylabel("frames", fontsize=9)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(depth_image, ax=axes[1:, :len(frames)], shrink=0.8, label="depth (m)", extend="max")
    fig.colorbar(motion_image, ax=axes[1:, len(frames):], shrink=0.8, label="P(moving)")
    return fig


def camera_figure(truth_cam0_T_cam: np.ndarray, readouts: dict[str, dict]) -> Figure:
    """Camera translation relative to frame 0 (cm, x / y / z per frame): truth (black) and each teacher."""
    fig = Figure(figsize=(9.0, 2.4), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True)
    frames = np.arange(len(truth_cam0_T_cam))
    for k, (ax, name) in enumerate(zip(axes, "xyz")):
        ax.plot(frames, 100 * truth_cam0_T_cam[:, k, 3], "k-o", ms=3, label="truth")
        for label, readout in readouts.items():
            ax.plot(frames, 100 * readout["cam0_T_cam"][:, k, 3], "--o", ms=3, label=label)
        ax.set_xlabel("frame")
        ax.set_ylabel(f"camera {name} (cm)")
    axes[0].legend(fontsize=7)
    fig.suptitle("camera position in frame 0's camera axes", fontsize=9)
    return fig


def token_figure(pca: dict[str, np.ndarray], grid: int) -> Figure:
    """Each teacher's g_0 tokens (F, grid * grid, 3 principal components as RGB), one row per teacher."""
    labels = list(pca)
    num_frames = next(iter(pca.values())).shape[0]
    fig = Figure(figsize=(1.0 * num_frames + 1.2, 1.1 * len(labels) + 0.5), layout="constrained")
    axes = fig.subplots(len(labels), num_frames, squeeze=False)
    for r, label in enumerate(labels):
        for f in range(num_frames):
            axes[r, f].imshow(pca[label][f].reshape(grid, grid, 3), interpolation="nearest")
            axes[r, f].set_xticks([])
            axes[r, f].set_yticks([])
            if r == 0:
                axes[r, f].set_title(f"frame {f}", fontsize=8)
        axes[r, 0].set_ylabel(f"g_0, {label}", fontsize=8)
    fig.suptitle(f"g_0: {grid} x {grid} tokens per frame, first 3 principal components as R, G, B "
                 "(each teacher on its own axes)", fontsize=9)
    return fig
