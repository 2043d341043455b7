"""docs/heldout_loss.png from results/heldout_loss.json (written by `gem4d-lite levers --heldout-loss RUN ...`): per
run, its training objective on training clips (dashed) and on validation clips (solid) at every snapshot.

    python scripts/make_heldout_loss_figure.py [--curves results/heldout_loss.json] [--figure docs/heldout_loss.png]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def plot_heldout(curves: dict[str, list[dict]], clips: int, figure: Path) -> None:
    """One color per run: the objective on the training clips (dashed) and the validation clips (solid), and a dot
    at the validation minimum, into ``figure`` (a PNG)."""
    fig, ax = plt.subplots(figsize=(8, 4.2))
    for k, (run, rows) in enumerate(curves.items()):
        color = f"C{k}"
        steps = [r["step"] for r in rows]
        label = run.removeprefix("lever_").replace("_", " ")
        ax.plot(steps, [r["val"] for r in rows], color=color, label=f"{label}: validation")
        ax.plot(steps, [r["train"] for r in rows], color=color, linestyle="--", label="training clips")
        best = min(rows, key=lambda r: r["val"])
        ax.plot([best["step"]], [best["val"]], "o", color=color)
    ax.set_xlabel("training step")
    ax.set_ylabel("L_vid (block-weighted)")
    ax.set_title(f"The training objective on {clips} training and {clips} validation clips, same noise")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--curves", type=Path, default=ROOT / "results" / "heldout_loss.json")
    parser.add_argument("--figure", type=Path, default=ROOT / "docs" / "heldout_loss.png")
    args = parser.parse_args()
    saved = json.loads(args.curves.read_text())
    plot_heldout(saved["curves"], saved["clips"], args.figure)
    print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
