"""docs/rollouts.png: held-out clips, the truth beside rollouts of the shipped world models (sampled at the
shipped guidance scale, SHIPPED_GUIDANCE).

    python scripts/make_rollout_figure.py [--models world_none_s0 world_dynamic_s0] [--clips 3]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gem4d_lite.eval.competence import clip_psnr, generate_clips  # noqa: E402
from gem4d_lite.data.clips import load_clips
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_vae, load_world_model
from gem4d_lite.models.world_model import SHIPPED_GUIDANCE, sampling_guidance

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["world_none_s0", "world_dynamic_s0"])
    parser.add_argument("--clips", type=int, default=3)
    parser.add_argument("--cache", default=str(ROOT / "cache"))
    args = parser.parse_args()
    vae = load_vae()
    # one clip per task from the validation split (held-out seeds): clips 0.. cycle through the 4 tasks
    clips = load_clips(args.cache, "val", progress=False).subset(slice(0, args.clips))
    rows = [("truth", clips.rgb)]
    for name in args.models:
        video, config, _ = load_world_model(checkpoint_dir() / name)
        rows.append((name, generate_clips(video, vae, config.tokenizer(), clips,
                                                guidance=sampling_guidance(config, SHIPPED_GUIDANCE))))
    frames = clips.rgb.shape[1]
    fig, axes = plt.subplots(len(rows) * args.clips, frames, figsize=(frames * 1.1, len(rows) * args.clips * 1.15))
    for c in range(args.clips):
        for r, (name, video_frames) in enumerate(rows):
            for f in range(frames):
                ax = axes[c * len(rows) + r, f]
                ax.imshow(video_frames[c, f])
                ax.set_xticks([])
                ax.set_yticks([])
            label = name if name == "truth" else f"{name}\n{clip_psnr(video_frames[c], clips.rgb[c]):.1f} dB"
            axes[c * len(rows) + r, 0].set_ylabel(label, fontsize=6)
        axes[c * len(rows), 0].set_title(f'"{clips.instructions[c]}"', fontsize=7, loc="left")
    copy = np.mean([clip_psnr(np.repeat(clip[:1], frames, 0), clip) for clip in clips.rgb])
    scale = "" if SHIPPED_GUIDANCE == 1.0 else f", guidance w {SHIPPED_GUIDANCE:g}"
    fig.suptitle(f"held-out clips: truth and rollouts (frame 0 = the true I_0{scale}); copy-I_0 floor {copy:.1f} dB",
                 fontsize=8)
    fig.tight_layout()
    out = ROOT / "docs" / "rollouts.png"
    fig.savefig(out, dpi=90)
    print("wrote", out)


if __name__ == "__main__":
    main()
