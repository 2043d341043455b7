"""Regenerate the README's pictures from the package's own output: python scripts/make_readme_figures.py

docs/world_tasks.png: one held-out sample episode per task (tiny_data/episodes), every frame,
with the visible exact point tracks drawn on it.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gem4d_lite.tiny_data import SAMPLE_EPISODES, sample_path  # noqa: E402
from gem4d_lite.viz.plots import track_colors  # noqa: E402
from gem4d_lite.world.episode import load_episode  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "docs"


def world_tasks_figure(path: Path) -> Path:
    episodes = [load_episode(sample_path(task)) for task, _ in SAMPLE_EPISODES]
    frames = episodes[0].num_frames
    fig, axes = plt.subplots(len(episodes), frames, figsize=(1.6 * frames, 1.75 * len(episodes)))
    for row, ep in zip(axes, episodes):
        colors = track_colors(ep.tracks.shape[1]) / 255.0
        for f, ax in enumerate(row):
            ax.imshow(ep.rgb[f], interpolation="nearest")
            vis = ep.visible[f]
            ax.scatter(ep.tracks[f, vis, 0], ep.tracks[f, vis, 1], s=3, c=colors[vis], linewidths=0, alpha=0.8)
            ax.set_axis_off()
        row[0].set_title(f'"{ep.instruction}"', fontsize=8, loc="left")
    fig.tight_layout(pad=0.3)
    fig.savefig(path, dpi=70)
    plt.close(fig)
    return path


if __name__ == "__main__":
    OUT.mkdir(exist_ok=True)
    print(world_tasks_figure(OUT / "world_tasks.png"))
