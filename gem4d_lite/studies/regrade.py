"""Re-grade the shipped per-frame models (VAE, depth estimator) on the current world's validation split.

They see one frame at a time, so a change of the camera path (not of the scenes) does not call for retraining;
this rewrites their held-out numbers in the checkpoint headers and records why in meta["note"].
Usage: gem4d-lite regrade-frame-models --note "..." [--cache cache]
"""

from __future__ import annotations

import numpy as np
import torch

from gem4d_lite.checkpoints.io import read_header, read_tensors, save_checkpoint, stored_precision
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_depth_estimator, load_vae
from gem4d_lite.data.clips import load_clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.metrics.depth import depth_metrics
from gem4d_lite.studies.recipes import episode_count, vae_validation_psnr
from gem4d_lite.tiny_data import write_manifest


def regrade_frame_models(cache: str, note: str) -> dict[str, dict]:
    """Rewrite the VAE's and the depth estimator's held-out numbers (on the validation clips in ``cache``) into
    their shipped headers, with ``note`` as meta["note"], and the manifest; returns the new numbers by model."""
    val = load_clips(cache, "val", count=episode_count("val"))
    frames = val.rgb.reshape(-1, *val.rgb.shape[2:])
    truth = val.depth.reshape(-1, *val.depth.shape[2:]).astype(np.float32)
    with torch.no_grad():
        estimator = load_depth_estimator()
        predicted = torch.cat([estimator.predict(to_model_images(frames[i : i + 256]))
                               for i in range(0, len(frames), 256)]).numpy()
    scores = [depth_metrics(predicted[i], truth[i]) for i in range(len(frames))]
    updates = {"vae": {"val_psnr_db": round(vae_validation_psnr(load_vae(), frames), 2)},
               "depth_estimator": {"val": {k: float(np.mean([s[k] for s in scores])) for k in scores[0]}}}
    for name, values in updates.items():
        stem = checkpoint_dir() / name
        header = read_header(stem)
        meta = {**header["meta"], **values, "val_frames": len(frames), "note": note}
        save_checkpoint(stem, read_tensors(stem), header["kind"], header["config"], meta,
                        precision=stored_precision(header))
    write_manifest()
    return updates
