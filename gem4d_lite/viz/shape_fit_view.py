"""The grasp on estimated depth: the noisy block cloud, the known cube fitted to its mask, and the chosen grasp.

Drawing only: it reads an :class:`~gem4d_lite.aids.pipeline.AIDSResult` that AIDS already produced.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from gem4d_lite.aids.config import ShapeConfig
from gem4d_lite.aids.pipeline import AIDSResult
from gem4d_lite.aids.shape_fit import shape_polygons

VIEWS = (("top view", 0, 1, "y (m)"), ("side view", 0, 2, "z (m)"))


def shape_fit_plot(result: AIDSResult, true_points: np.ndarray | None = None,
                   config: ShapeConfig = ShapeConfig()) -> plt.Figure:
    """Top (x-y) and side (x-z) views of the target's cloud lifted from AIDS's depth (colored by height), the
    fitted cube's outline (lime), the chosen grasp's jaw line (red) and, if given, the cloud the true depth
    gives (``true_points`` (M, 3) world m, gray)."""
    target = result.grounding.target if result.grounding is not None else None
    if target is None or not len(target.points):
        raise ValueError("the result has no grounded target cloud to draw")
    cloud = target.points
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    for ax, (title, i, j, label) in zip(axes, VIEWS):
        if true_points is not None:
            ax.scatter(true_points[:, i], true_points[:, j], s=6, c="0.7", label="cloud from true depth")
        dots = ax.scatter(cloud[:, i], cloud[:, j], s=8, c=cloud[:, 2], cmap="viridis",
                          label="cloud from estimated depth")
        if target.shape is not None:
            faces = shape_polygons(target.shape.kind, [target.shape.x, target.shape.y, target.shape.yaw], config)[0]
            for face in faces:
                ring = np.vstack([face, face[:1]])
                ax.plot(ring[:, i], ring[:, j], color="lime", lw=1.2)
            ax.plot([], [], color="lime", label=f"fitted {target.shape.kind} (mismatch {target.shape.mismatch:.2f})")
        if result.grasp is not None and result.grasp_candidates is not None:
            contacts = result.grasp_candidates.contacts[result.grasp.index]
            ax.plot(contacts[:, i], contacts[:, j], "o-", color="red", lw=2,
                    label=f"grasp, jaws {1000 * result.grasp.width:.0f} mm apart")
        ax.set(title=title, xlabel="x (m)", ylabel=label, aspect="equal")
    fig.subplots_adjust(bottom=0.3)
    fig.colorbar(dots, ax=axes, label="height z (m)", shrink=0.8)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", fontsize=8, ncol=2)
    return fig
