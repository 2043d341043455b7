"""Learning curves: validation PSNR and tracking of a run's intermediate snapshots vs the floors."""

from __future__ import annotations

import json
from pathlib import Path

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.loaders import load_world_model
from gem4d_lite.data.clips import Clips
from gem4d_lite.eval.competence import competence, floors
from gem4d_lite.models.vae import TinyVAE


def snapshot_stems(run_dir: str | Path, every: int = 1) -> list[Path]:
    """The stems ``run_dir/snapshots/step_NNNNNN`` whose step is a multiple of ``every``, by step."""
    if every < 1:
        raise ValueError(f"every must be a positive step count, got {every}")
    stems = [p.with_suffix("") for p in (Path(run_dir) / "snapshots").glob("step_*.json")]
    return sorted((s for s in stems if int(s.name.removeprefix("step_")) % every == 0),
                  key=lambda s: int(s.name.removeprefix("step_")))


def learning_curve(run_dir: str | Path, final_stem: str | Path | None, vae: TinyVAE, clips: Clips,
                   steps: int = 20, every: int = 1) -> list[dict]:
    """One row per snapshot (``run_dir/snapshots/step_*``) whose step is a multiple of ``every``, and
    the final checkpoint: ``{"step", "seconds", "psnr", "tracking", "copy_first_psnr",
    "zero_motion_tracking", "true_video_tracking"}`` (means over ``clips``; floors computed once)."""
    stems = snapshot_stems(run_dir, every)
    if final_stem is not None:
        stems.append(Path(final_stem))
    floor_values = floors(clips)
    rows = []
    for stem in stems:
        video, config, meta = load_world_model(stem)
        graded = competence(video, vae, config.tokenizer(), clips, steps=steps, floor_values=floor_values)
        header = read_header(stem)["meta"]
        rows.append({"step": header.get("step", header.get("steps")), "seconds": header.get("seconds"),
                     **graded.summary()})
    return rows


def write_curve(rows: list[dict], path: str | Path) -> Path:
    """Write the rows as JSON (creating the folder)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rows, indent=1))
    return path
