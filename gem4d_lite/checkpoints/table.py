"""Markdown tables of the shipped checkpoints, made from their own JSON headers (no numbers typed by hand).

    gem4d-lite checkpoints [--out results/checkpoints.md]
"""

from __future__ import annotations

import json
from pathlib import Path

from gem4d_lite.checkpoints.loaders import checkpoint_dir


def _size(stem: Path) -> str:
    return f"{stem.with_suffix('.safetensors').stat().st_size / 2**20:.2f} MiB"


def checkpoint_table(root: Path | None = None) -> str:
    """The markdown table of the checkpoints in ``root`` (default: the shipped ones), one row per header."""
    root = root or checkpoint_dir()
    headers = {p.stem: json.loads(p.read_text()) for p in sorted(root.glob("*.json")) if p.stem != "training_times"}
    times = json.loads((root / "training_times.json").read_text()) if (root / "training_times.json").exists() else {}

    lines = ["| checkpoint | size | stored as | steps | wall time | held-out numbers |", "|---|---|---|---|---|---|"]
    for name, header in headers.items():
        meta = header["meta"]
        if header["kind"] == "vae":
            numbers = f"reconstruction PSNR {meta['val_psnr_db']:.1f} dB on {meta['val_frames']} frames"
        elif header["kind"] == "teacher":
            v, s = meta["val"], meta["val_static"]
            numbers = (f"depth AbsRel {v['depth_abs_rel']:.3f}, camera {v['rotation_error_deg']:.2f} deg / "
                       f"{v['translation_error_cm']:.2f} cm, motion-mask IoU {v['motion_iou']:.2f} "
                       f"(static twins: AbsRel {s['depth_abs_rel']:.3f}, {s['rotation_error_deg']:.2f} deg)")
        elif header["kind"] == "depth_estimator":
            v = meta["val"]
            numbers = f"AbsRel {v['abs_rel']:.3f}, delta_1 {v['delta_1']:.3f} on {meta['val_frames']} frames"
        elif header["kind"] == "video_encoder":
            v = meta["val"]
            numbers = (f"task x color accuracy {v['accuracy']:.1%} on {meta['val_clips']} clips "
                       f"(chance {v['chance']:.1%}); the FVD-lite feature extractor")
        else:
            v = meta["val"]
            numbers = (f"PSNR {v['psnr']:.2f} dB (copy-I_0 {v['copy_first_psnr']:.2f}); tracking delta_avg "
                       f"{v['tracking']:.3f} (zero motion {v['zero_motion_tracking']:.3f}, true video "
                       f"{v['true_video_tracking']:.3f}); moving points {v['tracking_moving']:.3f} "
                       f"(zero motion {v['zero_motion_tracking_moving']:.3f})")
        seconds = times.get(name, meta.get("seconds"))
        lines.append(f"| `{name}` | {_size(root / name)} | {meta.get('stored_dtype', '')} | {meta.get('steps', '')} | "
                     f"{seconds / 60:.1f} min | {numbers} |")
    return "\n".join(lines) + "\n"
