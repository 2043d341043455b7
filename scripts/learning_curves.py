"""Learning curves of the world models against the two floors, from the runs' snapshots.

Reads ``cache/runs/world_<variant>_s<seed>/snapshots`` (written by `gem4d-lite train all`) and the
final checkpoints (the shipped one in tiny_data/checkpoints, else the run's own), grades each on the
first 32 validation clips (held-out seeds) and writes results/learning_curves.json,
docs/learning_curves.png and, when both ``none`` and ``dynamic`` runs are there,
results/learning_curves.md (their per-step paired difference).

    python scripts/learning_curves.py [--runs world_none_s0 world_dynamic_s0] [--clips 32] [--every 1000]
                                     [--checkpoints DIR] [--out results/learning_curves.json]
                                     [--figure docs/learning_curves.png] [--add] [--plot-only]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gem4d_lite.eval.learning_curve import learning_curve  # noqa: E402
from gem4d_lite.data.clips import load_clips
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_vae

ROOT = Path(__file__).resolve().parents[1]


def by_variant(curves: dict[str, list[dict]]) -> dict[str, list[list[dict]]]:
    """Group runs ``world_<variant>_s<seed>`` by variant (the equal-compute run is its own group)."""
    groups: dict[str, list[list[dict]]] = {}
    for run, rows in curves.items():
        groups.setdefault(run.removeprefix("world_").rsplit("_s", 1)[0], []).append(rows)
    return groups


def difference_table(curves: dict[str, list[dict]], a: str = "none", b: str = "dynamic") -> str:
    """Markdown: per snapshot step, mean +- sd over seeds of ``a`` and ``b`` and the mean paired
    (same seed index) difference b - a, with how many seed pairs favor ``b``, per metric."""
    groups = by_variant(curves)
    if a not in groups or b not in groups:
        return ""
    seeds = min(len(groups[a]), len(groups[b]))
    steps = [r["step"] for r in groups[a][0]]
    lines = [f"| step | metric | {a} ({seeds} seeds) | {b} ({seeds} seeds) | {b} - {a} | seeds where {b} is better |",
             "|---|---|---|---|---|---|"]
    for i, step in enumerate(steps):
        for key, fmt in (("psnr", ".2f"), ("tracking", ".3f"), ("tracking_moving", ".3f")):
            x = np.array([rows[i][key] for rows in groups[a][:seeds]])
            y = np.array([rows[i][key] for rows in groups[b][:seeds]])
            lines.append(f"| {step} | {key} | {x.mean():{fmt}} ± {x.std(ddof=1):{fmt}} | {y.mean():{fmt}} ± "
                         f"{y.std(ddof=1):{fmt}} | {(y - x).mean():+{fmt}} | {int(((y - x) > 0).sum())} of {seeds} |")
    return "\n".join(lines) + "\n"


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
    parser.add_argument("--runs", nargs="+", default=["world_none_s0", "world_dynamic_s0"])
    parser.add_argument("--clips", type=int, default=32)
    parser.add_argument("--every", type=int, default=1000, help="grade the snapshots at multiples of this step")
    parser.add_argument("--cache", default=str(ROOT / "cache"))
    parser.add_argument("--checkpoints", default=str(checkpoint_dir()),
                        help="where the runs' final checkpoints are (else the run's own is graded)")
    parser.add_argument("--out", default=str(ROOT / "results" / "learning_curves.json"), help="the JSON; the .md beside it")
    parser.add_argument("--figure", default=str(ROOT / "docs" / "learning_curves.png"))
    parser.add_argument("--add", action="store_true", help="keep the curves already in --out")
    parser.add_argument("--plot-only", action="store_true", help="redraw the figure and the table from --out")
    args = parser.parse_args()
    out, figure = Path(args.out), Path(args.figure)
    if args.plot_only:
        saved = json.loads(out.read_text())
        plot_curves(saved["curves"], saved["val_clips"], figure)
        out.with_suffix(".md").write_text(difference_table(saved["curves"]))
        print("wrote", figure, "and", out.with_suffix(".md"))
        return
    vae = load_vae()
    clips = load_clips(args.cache, "val", progress=False).subset(slice(0, args.clips))
    curves = json.loads(out.read_text())["curves"] if args.add and out.exists() else {}
    for run in args.runs:
        shipped = Path(args.checkpoints) / run
        final = shipped if shipped.with_suffix(".json").exists() else Path(args.cache) / "runs" / run / "world_model"
        curves[run] = learning_curve(Path(args.cache) / "runs" / run, final, vae, clips, every=args.every)
        print(run, [(r["step"], round(r["psnr"], 2), round(r["tracking"], 3)) for r in curves[run]], flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"val_clips": args.clips, "curves": curves}, indent=1))
    plot_curves(curves, args.clips, figure)
    out.with_suffix(".md").write_text(difference_table(curves))
    print("wrote", out, out.with_suffix(".md"), "and", figure)


if __name__ == "__main__":
    main()
