"""docs/learning_curves.png from results/learning_curves.json (written by `gem4d-lite eval --learning-curves`):
per variant the mean over seeds at each snapshot and the seeds' range, beside the floors and the tracker's ceiling.

    python scripts/make_learning_curves_figure.py [--curves results/learning_curves.json] [--figure docs/learning_curves.png]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gem4d_lite.eval.learning_curve import by_variant  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def plot_curves(curves: dict[str, list[dict]], clips: int, figure: Path) -> None:
    """Per variant: the mean over seeds at each snapshot and the seeds' range (shaded), beside the
    floors and the tracker's ceiling, into ``figure`` (a PNG)."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    first = next(iter(curves.values()))[0]
    for ax, key, floor, ceiling, label in (
        (axes[0], "psnr", "copy_first_psnr", None, "PSNR of future frames (dB)"),
        (axes[1], "tracking", "zero_motion_tracking", "true_video_tracking", "tracking delta_avg"),
        (axes[2], "tracking_moving", "zero_motion_tracking_moving", "true_video_tracking_moving",
         "tracking delta_avg, points that move"),
    ):
        for variant, runs in by_variant(curves).items():
            steps = [r["step"] for r in runs[0]]
            if any([r["step"] for r in rows] != steps for rows in runs):
                raise ValueError(f"the {variant} runs have different snapshot steps")
            values = np.array([[r[key] for r in rows] for rows in runs])  # (seeds, snapshots)
            seeds = f"{len(runs)} seed{'s' if len(runs) > 1 else ''}"
            line, = ax.plot(steps, values.mean(0), marker="o", label=f"{variant} ({seeds})")
            if len(runs) > 1:
                ax.fill_between(steps, values.min(0), values.max(0), color=line.get_color(), alpha=0.2)
        ax.axhline(first[floor], color="k", ls="--", label=floor.replace("_", " ") + " (floor)")
        if ceiling:
            ax.axhline(first[ceiling], color="g", ls=":", label="tracker on true video (ceiling)")
        ax.set_xlabel("training step")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.suptitle(f"world models on {clips} held-out clips (validation seeds): mean over seeds, shaded: seed range")
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--curves", default=str(ROOT / "results" / "learning_curves.json"))
    parser.add_argument("--figure", default=str(ROOT / "docs" / "learning_curves.png"))
    args = parser.parse_args()
    saved = json.loads(Path(args.curves).read_text())
    plot_curves(saved["curves"], saved["val_clips"], Path(args.figure))
    print("wrote", args.figure)


if __name__ == "__main__":
    main()
