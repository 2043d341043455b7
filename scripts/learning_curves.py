"""Learning curves of the world models against the two floors, from the runs' snapshots.

Reads ``cache/runs/world_<variant>_s<seed>/snapshots`` (written by `gem4d-lite train all`) and the
final checkpoints (the shipped one in tiny_data/checkpoints, else the run's own), grades each on the first 32 validation clips
(held-out seeds) and writes results/learning_curves.json and docs/learning_curves.png.

    python scripts/learning_curves.py [--runs world_none_s0 world_dynamic_s0] [--clips 32]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gem4d_lite.eval.learning_curve import learning_curve  # noqa: E402
from gem4d_lite.train.clips import load_clips  # noqa: E402
from gem4d_lite.train.loaders import checkpoint_dir, load_vae  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", nargs="+", default=["world_none_s0", "world_dynamic_s0"])
    parser.add_argument("--clips", type=int, default=32)
    parser.add_argument("--cache", default=str(ROOT / "cache"))
    parser.add_argument("--add", action="store_true", help="keep the curves already in results/learning_curves.json")
    args = parser.parse_args()
    vae = load_vae()
    clips = load_clips(args.cache, "val", progress=False).subset(slice(0, args.clips))
    out = ROOT / "results" / "learning_curves.json"
    curves = json.loads(out.read_text())["curves"] if args.add and out.exists() else {}
    for run in args.runs:
        shipped = checkpoint_dir() / run
        final = shipped if shipped.with_suffix(".json").exists() else Path(args.cache) / "runs" / run / "world_model"
        curves[run] = learning_curve(Path(args.cache) / "runs" / run, final, vae, clips)
        print(run, [(r["step"], round(r["psnr"], 2), round(r["tracking"], 3)) for r in curves[run]], flush=True)
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"val_clips": args.clips, "curves": curves}, indent=1))

    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    first = next(iter(curves.values()))[0]
    for ax, key, floor, ceiling, label in (
        (axes[0], "psnr", "copy_first_psnr", None, "PSNR of future frames (dB)"),
        (axes[1], "tracking", "zero_motion_tracking", "true_video_tracking", "tracking delta_avg"),
        (axes[2], "tracking_moving", "zero_motion_tracking_moving", "true_video_tracking_moving",
         "tracking delta_avg, points that move"),
    ):
        for run, rows in curves.items():
            ax.plot([r["step"] for r in rows], [r[key] for r in rows], marker="o", label=run)
        ax.axhline(first[floor], color="k", ls="--", label=floor.replace("_", " ") + " (floor)")
        if ceiling:
            ax.axhline(first[ceiling], color="g", ls=":", label="tracker on true video (ceiling)")
        ax.set_xlabel("training step")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.suptitle(f"world models on {args.clips} held-out clips (validation seeds)")
    fig.tight_layout()
    (ROOT / "docs").mkdir(exist_ok=True)
    fig.savefig(ROOT / "docs" / "learning_curves.png", dpi=110)
    print("wrote", out, "and docs/learning_curves.png")


if __name__ == "__main__":
    main()
