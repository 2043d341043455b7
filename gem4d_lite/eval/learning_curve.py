"""Learning curves: validation PSNR and tracking of a run's intermediate snapshots vs the floors.

``gem4d-lite eval --learning-curves [--runs world_none_s0 world_dynamic_s0] [--clips 32] [--every 1000]
[--checkpoints DIR] [--cache cache] [--out results] [--add] [--tables-only]`` reads
``cache/runs/<run>/snapshots`` (written by `gem4d-lite train all`) and the final checkpoints (the shipped
one in --checkpoints, else the run's own), grades each on the first --clips validation clips (held-out
seeds) and writes results/learning_curves.json and, when both ``none`` and ``dynamic`` runs are there,
results/learning_curves.md (their per-step paired difference). ``python scripts/make_learning_curves_figure.py``
draws docs/learning_curves.png from the JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

from gem4d_lite.checkpoints.io import read_header
import numpy as np

from gem4d_lite.checkpoints.loaders import load_vae, load_world_model
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.data.clips import Clips, load_clips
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


RESULT_NAME = "learning_curves"  # results/<this>.json and .md


def learning_curves(runs: list[str], clip_count: int, every: int, cache: str | Path, checkpoints: str | Path,
                    out: str | Path, add: bool = False, command: str = "") -> dict[str, list[dict]]:
    """Grade every run's snapshots and final checkpoint (see the module docstring); writes
    ``out/learning_curves.json`` (keeping the runs already there with ``add``; ``command``: what made it) and the
    .md; returns the curves."""
    path = Path(out) / f"{RESULT_NAME}.json"
    vae = load_vae()
    clips = load_clips(cache, "val", progress=False).subset(slice(0, clip_count))
    earlier = json.loads(path.read_text()) if add and path.exists() else None
    curves = dict(earlier["curves"]) if earlier else {}
    for run in runs:
        shipped = Path(checkpoints) / run
        final = shipped if shipped.with_suffix(".json").exists() else Path(cache) / "runs" / run / "world_model"
        curves[run] = learning_curve(Path(cache) / "runs" / run, final, vae, clips, every=every)
    path.parent.mkdir(parents=True, exist_ok=True)
    result = stamp({"val_clips": clip_count, "command": command, "curves": curves}, earlier)
    path.write_text(json.dumps(result, indent=1))
    path.with_suffix(".md").write_text(difference_table(curves))
    return curves


def rewrite_table(out: str | Path) -> Path:
    """Rewrite ``out/learning_curves.md`` from the curves saved in the JSON beside it; returns its path."""
    path = Path(out) / f"{RESULT_NAME}.json"
    saved = json.loads(path.read_text())
    path.with_suffix(".md").write_text(difference_table(saved["curves"]))
    return path.with_suffix(".md")
