"""A run's training objective on training clips and on held-out clips, snapshot by snapshot: where it memorizes.

The flow-matching loss a world model was trained on (L_vid with its config's block weights, `WorldModelJob`),
evaluated with the same noise and the same flow times (`TIMES`) on the first clips of the training split and of
the validation split, for every snapshot of a run (``cache/runs/<run>/snapshots``) and its final checkpoint. A
model that learns the task sees both fall together; one that memorizes its episodes sees the training loss fall
while the held-out one stops falling or rises. The latents go into each model's own flow space (its
``residual_scale``, set from its training data), never one rebuilt from the clips graded.

    gem4d-lite levers --heldout-loss "instruction tokens, 5x the compute, EMA 0.999, seed 1"
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_vae, load_world_model
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.data.clips import Clips, load_clips
from gem4d_lite.eval.learning_curve import snapshot_stems
from gem4d_lite.flow.losses import flow_matching_loss
from gem4d_lite.flow.path import interpolate, target_velocity
from gem4d_lite.models.vae import TinyVAE, encode_clips
from gem4d_lite.models.video_dit import VideoDiT
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.world_model_job import clip_weights, object_weights

TIMES = (0.2, 0.4, 0.6, 0.8, 0.95)  # flow times the loss is averaged over (t = 1 is noise)
RESULT_NAME = "heldout_loss"
SPLITS = ("train", "val")


def clip_flow_loss(video: VideoDiT, config: WorldModelConfig, latents: torch.Tensor, clips: Clips,
                   times: tuple[float, ...] = TIMES, noise_seed: int = 0, batch: int = 32) -> dict[str, list[float]]:
    """At each flow time: ``"objective"``, L_vid as weighted in training (no instruction dropout), and
    ``"gripper"``, the squared velocity error on the gripper's latent cells alone (each cell weighted by the share
    of its pixels that show the gripper in the frame or in I_0, over all clips), one value per time each.

    latents: (N, F + 1, C, h, w) the VAE latents of ``clips`` (`encode_clips`); the noise of clip i is the same
    for every time and every model (seed ``noise_seed``), so two snapshots differ only in their weights."""
    if video.depth_channels:
        raise ValueError("the held-out loss reads RGB latents only; a model with depth channels needs its depth")
    ids = config.tokenizer().encode(list(clips.instructions))
    weights = clip_weights(clips, config)
    gripper = object_weights(clips.gripper, config.latent_size, 1.0) - 1.0  # (N, F, 1, h, w) gripper coverage
    generator = torch.Generator().manual_seed(noise_seed)
    noise = torch.randn(latents[:, 1:].shape, generator=generator)
    objective, gripper_error = np.zeros(len(times)), np.zeros(len(times))
    with torch.no_grad():
        for start in range(0, len(latents), batch):
            part = slice(start, start + batch)
            first = latents[part, 0]
            x = video.to_flow_space(latents[part, 1:], first)
            w = weights[part].expand_as(x) if weights is not None else None
            for k, t in enumerate(times):
                tt = torch.full((len(x),), float(t))
                velocity = video(interpolate(x, noise[part], tt), tt, first, ids[part])
                objective[k] += float(flow_matching_loss(velocity, x, noise[part], mask=w)) * len(x)
                squared = (velocity - target_velocity(x, noise[part])) ** 2
                gripper_error[k] += float((squared.mean(dim=2, keepdim=True) * gripper[part]).sum())
    coverage = float(gripper.sum())
    return {"objective": (objective / len(latents)).tolist(),
            "gripper": (gripper_error / coverage).tolist() if coverage > 0 else [float("nan")] * len(times)}


def loss_curve(run_dir: str | Path, final_stem: str | Path | None, latents: dict[str, torch.Tensor],
               clips: dict[str, Clips], progress: bool = True) -> list[dict]:
    """One row per snapshot of ``run_dir`` and the final checkpoint: {"step", "train", "val", "train_gripper",
    "val_gripper", "train_by_t", "val_by_t"} (the objective and the gripper cells' error, means over TIMES; the
    objective per time), ``latents`` and ``clips`` keyed by split."""
    stems = snapshot_stems(run_dir)
    if final_stem is not None and Path(final_stem).with_suffix(".json").exists():
        stems.append(Path(final_stem))
    rows = []
    for stem in tqdm(stems, desc=Path(run_dir).name, disable=not progress):
        video, config, _ = load_world_model(stem)
        video.eval()
        header = read_header(stem)["meta"]
        row = {"step": header.get("step", header.get("steps"))}
        for split in SPLITS:
            losses = clip_flow_loss(video, config, latents[split], clips[split])
            row[split], row[f"{split}_gripper"] = float(np.mean(losses["objective"])), float(np.mean(losses["gripper"]))
            row[f"{split}_by_t"] = losses["objective"]
        rows.append(row)
    return rows


def heldout_markdown(curves: dict[str, list[dict]], clip_count: int, commands: list[dict] | None = None) -> str:
    """Per run: the training and held-out objective at each snapshot, their gap, and the held-out minimum; then the
    commands that made the curves."""
    lines = [f"The training objective (L_vid, block-weighted, mean over flow times {', '.join(map(str, TIMES))}) on "
             f"the first {clip_count} training clips and the first {clip_count} validation clips, same noise for "
             "every snapshot (`studies.heldout_loss`), and the squared velocity error on the gripper's latent cells "
             "alone (not weighted in training). A gap that widens while the validation loss stops falling is "
             "memorization.", ""]
    for run, rows in curves.items():
        best = min(rows, key=lambda r: r["val"])
        lines += [f"**{run}** (validation minimum at step {best['step']}: {best['val']:.3f})", "",
                  "| step | training clips | validation clips | gap | gripper cells: training | validation |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {r['step']} | {r['train']:.3f} | {r['val']:.3f} | {r['val'] - r['train']:+.3f} | "
                  f"{r['train_gripper']:.3f} | {r['val_gripper']:.3f} |" for r in rows]
        lines.append("")
    if commands:
        lines.append("Commands: " + "; ".join(f"`{c['command']}`" for c in commands) + ".")
    return "\n".join(lines) + "\n"


def heldout_losses(runs: list[str], clip_count: int, cache: str | Path, out: str | Path,
                   checkpoints: str | Path | None = None, add: bool = True, command: str = "",
                   progress: bool = True) -> dict[str, list[dict]]:
    """The curves of ``runs`` (folder names under ``cache/runs``; the final checkpoint is the run's own
    world_model, else ``checkpoints/<run>``, default the shipped checkpoints, where the VAE is read too); writes
    ``out/heldout_loss.json`` and .md, keeping the other runs already there with ``add``."""
    checkpoints = Path(checkpoints) if checkpoints else checkpoint_dir()
    vae: TinyVAE = load_vae(checkpoints / "vae")
    clips = {split: load_clips(cache, split, count=clip_count, progress=False) for split in SPLITS}
    latents = {split: encode_clips(vae, c.rgb) for split, c in clips.items()}
    path = Path(out) / f"{RESULT_NAME}.json"
    earlier = json.loads(path.read_text()) if add and path.exists() else None
    if earlier and earlier.get("clips") != clip_count:
        earlier = None  # curves over other clips are not comparable
    curves = dict(earlier["curves"]) if earlier else {}
    for run in runs:
        run_dir = Path(cache) / "runs" / run
        if not (run_dir / "snapshots").is_dir():
            raise FileNotFoundError(f"no snapshots in {run_dir}")
        own = run_dir / "world_model"
        final = own if own.with_suffix(".json").exists() else checkpoints / run
        curves[run] = loss_curve(run_dir, final, latents, clips, progress)
    commands = [c for c in (earlier or {}).get("commands", []) if c.get("runs") != runs] + [
        {"command": command, "runs": runs}]  # what made each run's curve (a rerun replaces its entry)
    result = stamp({"clips": clip_count, "times": list(TIMES), "commands": commands, "curves": curves}, earlier)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1))
    path.with_suffix(".md").write_text(heldout_markdown(curves, clip_count, commands))
    return curves
