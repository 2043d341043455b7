"""Shared colors and point clouds, and matplotlib strips of an episode for notebooks.

`track_colors` gives each track a stable color (the same track index always gets the same
color, in every viewer), and `frame_point_cloud` back-projects one frame's depth to colored
world points; rerun_log and meshcat_scene both use them.

The figures are built on `matplotlib.figure.Figure` directly (no pyplot, no GUI backend), so
they work headless (Agg) and do not pile up in pyplot's figure list; in a notebook a returned
Figure displays itself.
"""

from __future__ import annotations

import colorsys

import numpy as np
from matplotlib.figure import Figure

from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.world.episode import Episode

GOLDEN_RATIO_CONJUGATE = 0.618033988749895
DEFAULT_SKIP_INSTANCES = ("room",)  # the walls only close the scene; they would swamp a 3D view


def track_colors(num_tracks: int) -> np.ndarray:
    """Stable, well-spread colors (P, 3) uint8 for tracks 0..P-1 (hue steps by the golden ratio)."""
    hues = (np.arange(num_tracks) * GOLDEN_RATIO_CONJUGATE) % 1.0
    rgb = [colorsys.hsv_to_rgb(h, 0.85, 0.95) for h in hues]
    return np.round(np.asarray(rgb, dtype=np.float64).reshape(-1, 3) * 255).astype(np.uint8)


def frame_point_cloud(episode: Episode, frame: int,
                      skip_instances: tuple[str, ...] = DEFAULT_SKIP_INSTANCES) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) in meters and their colors (N, 3) uint8 back-projected from one frame's depth.

    Pixels whose instance name is in `skip_instances` are left out (by default the room's walls).
    """
    if not 0 <= frame < episode.num_frames:
        raise IndexError(f"frame {frame} out of range for an episode of {episode.num_frames} frames")
    points = depth_to_points(episode.depth[frame], episode.K, episode.world_T_cam[frame])  # (H, W, 3)
    skip_ids = [i for i, name in enumerate(episode.instance_names) if name in skip_instances]
    keep = ~np.isin(episode.instance[frame], skip_ids)
    return points[keep], episode.rgb[frame][keep]


def _strip(num_frames: int, panel_inches: float = 1.8) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(panel_inches * num_frames, panel_inches * 1.15), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, num_frames))
    for f, ax in enumerate(axes):
        ax.set_axis_off()
        ax.set_title(f"frame {f}", fontsize=8)
    return fig, axes


def frame_strip(episode: Episode, tracks: bool = True, marker_size: float = 4.0) -> Figure:
    """The RGB frames side by side; with `tracks`, each visible track point drawn in its track color."""
    fig, axes = _strip(episode.num_frames)
    colors = track_colors(episode.tracks.shape[1]) / 255.0
    for f, ax in enumerate(axes):
        ax.imshow(episode.rgb[f], interpolation="nearest")  # pixel (u, v) is drawn centered on (u, v)
        if tracks:
            vis = episode.visible[f]
            uv = episode.tracks[f, vis]
            ax.scatter(uv[:, 0], uv[:, 1], s=marker_size, c=colors[vis], linewidths=0)
    fig.suptitle(episode.instruction, fontsize=9)
    return fig


def depth_range(episode: Episode, skip_instances: tuple[str, ...] = DEFAULT_SKIP_INSTANCES) -> tuple[float, float]:
    """(min, max) depth in meters over all frames, ignoring `skip_instances` (the far walls would flatten the scale)."""
    skip_ids = [i for i, name in enumerate(episode.instance_names) if name in skip_instances]
    depth = episode.depth[~np.isin(episode.instance, skip_ids)]
    depth = depth if depth.size else episode.depth.ravel()
    return float(depth.min()), float(depth.max())


def depth_strip(episode: Episode, cmap: str = "viridis") -> Figure:
    """The depth maps side by side on one shared color scale (`depth_range`: walls saturate), colorbar in meters."""
    fig, axes = _strip(episode.num_frames)
    low, high = depth_range(episode)
    image = None
    for f, ax in enumerate(axes):
        image = ax.imshow(episode.depth[f], cmap=cmap, vmin=low, vmax=high, interpolation="nearest")
    fig.colorbar(image, ax=list(axes), shrink=0.8, label="depth (m)", extend="max")
    return fig
