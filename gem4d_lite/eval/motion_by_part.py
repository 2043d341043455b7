"""Which motion do the world models learn? Tracking split by part, and the gripper and object followed by color.

"Points that move" (the moving-point column of the tables) mixes the arm, which the expert drives
toward the named object, with the object the arm then moves. This splits the tracks of the first
``--clips`` VALIDATION episodes by part (`eval.competence.track_parts`) and grades, per part, the LK
tracker on: the true frames (the tracker's ceiling), zero motion (the floor), and one rollout per
episode of every shipped seed of each variant (the protocol's noise for generation 0). It also prints
how far each part's points travel in the true tracks (median over points of the largest displacement
from frame 0, in pixels), so the floor can be read as "how much motion there is to get right".

The second table is tracker-free (`eval.part_motion`): the gripper's and the moved block's image
centroid, followed by color in each video, against their true centroids from the instance masks
(mean error over frames 1..8 in pixels, the fraction of frames where the part was found, and the
median over clips of how far along its true path the part got by the last frame: 0 = stood still,
1 = arrived). The third table splits the path progress by task (the block only moves when the
task moves it). The fourth gives, per task that moves a block, the gripper's closest approach to it
(`eval.part_motion.closest_approach_px`): the block only moves once the gripper gets there. The fifth is the
last frame (`eval.motion_grades`): how far the gripper and the block end from where they should (median over
clips, px), and the share of rollouts whose block is lost in it (smeared or recolored), whose gripper went for
another object of the instructed one's kind, or reached none: progress bought with overshoot or smears shows
here. `redo_task_tables` (`--tasks-only`) redraws the third and fourth from the per-clip values in the JSON.
Beside the true frames, every table grades the VAE's reconstruction of them: what the latent grid keeps of the
motion, the ceiling of any world model decoded by that VAE.

    gem4d-lite eval --motion [--clips 32] [--variants none,dynamic] [--checkpoints DIR]
                             [--extra 'NAME=STEM[,STEM...]' ...] [--out results] [--tasks-only]
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from gem4d_lite.checkpoints.loaders import load_vae, load_world_model
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.data.clips import clips_from_episodes
from gem4d_lite.eval.competence import PARTS, generate_clips, track_parts, tracking_by_part
from gem4d_lite.eval.motion_grades import MotionGrades, grade_motion, summarize
from gem4d_lite.eval.part_motion import closest_approach_px, part_errors
from gem4d_lite.eval.protocol import guidance_words, noise_seed, require_guidable
from gem4d_lite.eval.tables import shipped_stems
from gem4d_lite.eval.vae_reconstruction import vae_reconstructions
from gem4d_lite.models.world_model import SHIPPED_GUIDANCE, check_guidance_scale, sampling_guidance
from gem4d_lite.world.dataset import build_dataset, open_dataset

RESULT_NAME = "motion_by_part"  # results/<this>.json and .md


def by_part(frames: np.ndarray | None, clips, parts: list[np.ndarray]) -> np.ndarray:
    """(N, len(PARTS)) delta_avg per clip and part; frames (N, F, H, W, 3) or None (zero motion)."""
    size = clips.rgb.shape[2:4]
    return np.array([[tracking_by_part(None if frames is None else frames[i], clips.tracks[i], clips.visible[i],
                                       parts[i], size)[p] for p in PARTS] for i in range(len(clips))])


FOLLOWED = ("gripper", "object")
FOLLOWED_COLUMNS = (("error_px", "error (px)", "{:.1f}"), ("found", "found", "{:.0%}"),
                    ("progress", "path progress", "{:.2f}"))
PROGRESS = [key for key, _, _ in FOLLOWED_COLUMNS].index("progress")


def centroid_errors(frames: np.ndarray | None, episodes: list) -> np.ndarray:
    """(N, len(FOLLOWED), 3) [error_px, found, progress] per episode and part (NaN where the episode
    has no such part, e.g. the object of a reach); frames (N, F, H, W, 3) or None (zero motion)."""
    out = np.full((len(episodes), len(FOLLOWED), len(FOLLOWED_COLUMNS)), np.nan)
    for i, episode in enumerate(episodes):
        for part, value in part_errors(None if frames is None else frames[i], episode).items():
            out[i, FOLLOWED.index(part)] = [value[key] for key, _, _ in FOLLOWED_COLUMNS]
    return out


def closest_approaches(frames: np.ndarray | None, episodes: list) -> np.ndarray:
    """(N,) the gripper's closest approach (px) to the moved block per episode (NaN: no block)."""
    return np.array([closest_approach_px(None if frames is None else frames[i], e) for i, e in enumerate(episodes)])


def summarize_followed(values: np.ndarray) -> np.ndarray:
    """(seeds, clips, parts, columns) -> (seeds, parts, columns): mean over clips, median for progress."""
    out = np.nanmean(values, axis=1)
    out[..., PROGRESS] = np.nanmedian(values[..., PROGRESS], axis=1)
    return out


def seed_median_cell(values: np.ndarray, fmt: str = "{:.2f}") -> str:
    """(seeds, clips) -> "median over clips, mean ± sd over seeds" ("-" when every value is NaN)."""
    if np.isnan(values).all():
        return "-"
    medians = np.nanmedian(values, axis=1)
    medians = medians[np.isfinite(medians)]  # a seed whose follower lost the part in every clip has none
    return fmt.format(medians.mean()) + (f" ± {fmt.format(medians.std(ddof=1))}" if len(medians) > 1 else "")


def task_table(followed_per_clip: dict[str, list], tasks: list[str]) -> list[str]:
    """Markdown lines: the gripper's and the object's path progress per task (median over the task's
    clips, then mean ± sd over seeds); followed_per_clip: row -> (seeds, clips, parts, columns)."""
    names = sorted(set(tasks))
    lines = ["| row | " + " | ".join(f"{task}: gripper / object" for task in names) + " |",
             "|---|" + "---|" * len(names)]
    tasks = np.array(tasks)
    for name, values in followed_per_clip.items():
        values = np.asarray(values, dtype=float)
        cells = [" / ".join(seed_median_cell(values[:, tasks == task, j, PROGRESS]) for j in range(len(FOLLOWED)))
                 for task in names]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


CONTACT_PX = 7.0  # "the gripper got to the block": within this of it (true frames: 4-6 px; VAE reconstructions: 6-7)


def approach_table(approach_per_clip: dict[str, list], followed_per_clip: dict[str, list], tasks: list[str]) -> list[str]:
    """Markdown lines, per task that moves a block: the gripper's closest approach to it (px; median
    over the task's clips, then mean ± sd over seeds) and the block's path progress in the rollouts
    where the gripper came within CONTACT_PX (median over those clips of every seed, and how many).
    approach_per_clip: row -> (seeds, clips); followed_per_clip: row -> (seeds, clips, parts, columns)."""
    tasks = np.array(tasks)
    names = [task for task in sorted(set(tasks))
             if not np.isnan(np.asarray(next(iter(approach_per_clip.values())), dtype=float)[:, tasks == task]).all()]
    lines = ["| row | " + " | ".join(f"{task}: closest approach (px) / block progress within {CONTACT_PX:.0f} px"
                                      for task in names) + " |",
             "|---|" + "---|" * len(names)]
    object_index = FOLLOWED.index("object")
    for name, values in approach_per_clip.items():
        values = np.asarray(values, dtype=float)
        progress = np.asarray(followed_per_clip[name], dtype=float)[:, :, object_index, PROGRESS]
        cells = []
        for task in names:
            reached = progress[:, tasks == task][values[:, tasks == task] < CONTACT_PX]
            reached = reached[np.isfinite(reached)]
            after = f"{np.median(reached):.2f} (n = {len(reached)})" if len(reached) else "- (n = 0)"
            cells.append(f"{seed_median_cell(values[:, tasks == task], '{:.1f}')} / {after}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def parse_extra(extra: str) -> tuple[str, list[Path]]:
    """``"NAME=STEM[,STEM...]"`` -> (row name, checkpoint stems: one model's seeds); every STEM.json must exist."""
    name, _, stems = extra.partition("=")
    paths = [Path(stem) for stem in stems.split(",") if stem]
    if not name or not paths or not all(path.with_suffix(".json").exists() for path in paths):
        raise ValueError(f"argument --extra: wants NAME=STEM[,STEM...] with every STEM.json present, got {extra!r}")
    return name, paths


LAST_FRAME_COLUMNS = (("gripper_final_error_px", "gripper final error (px)", "{:.1f}"),
                      ("object_final_error_px", "block final error (px)", "{:.1f}"),
                      ("object_lost", "block lost", "{:.0%}"),
                      ("other_object", "went for another of its kind", "{:.0%}"),
                      ("reached_none", "reached none", "{:.0%}"))


def last_frame_summaries(grades: list[MotionGrades], ceiling: MotionGrades) -> list[dict]:
    """Per seed, `eval.motion_grades.summarize` (task -> column -> value) of that seed's rollouts."""
    return [summarize(g, ceiling) for g in grades]


def last_frame_table(summaries: dict[str, list[dict]]) -> list[str]:
    """Markdown lines: the last-frame columns over all clips, then the gripper's final error per task; each cell
    the mean ± sd over seeds of the per-seed value. summaries: row -> per seed, task -> column -> value."""
    tasks = sorted(t for t in next(iter(summaries.values()))[0] if t != "all")
    lines = ["| row | " + " | ".join(title for _, title, _ in LAST_FRAME_COLUMNS) + " | gripper final error (px): "
             + " / ".join(tasks) + " |", "|---|" + "---|" * (len(LAST_FRAME_COLUMNS) + 1)]

    def cell(per_seed: list[dict], task: str, key: str, fmt: str) -> str:
        values = np.array([s[task].get(key, np.nan) for s in per_seed], dtype=float)
        values = values[np.isfinite(values)]
        if not len(values):
            return "-"
        return fmt.format(values.mean()) + (f" ± {fmt.format(values.std(ddof=1))}" if len(values) > 1 else "")

    for name, per_seed in summaries.items():
        cells = [cell(per_seed, "all", key, fmt) for key, _, fmt in LAST_FRAME_COLUMNS]
        cells.append(" / ".join(cell(per_seed, t, "gripper_final_error_px", "{:.1f}") for t in tasks))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


FOOTNOTE = ("First table: LK delta_avg per part; second: the followed centroids; third: path progress by task; "
            "fourth: the gripper's closest approach to the block it should move, and how far the block got "
            "where the gripper reached it; fifth: the last frame (median final errors, share of rollouts).")


def redo_task_tables(out: str | Path) -> str:
    """Redraw the per-task and closest-approach tables from the per-clip values saved in ``out`` (the JSON);
    rewrites it and the .md beside it; returns the markdown."""
    out = Path(out)
    saved = json.loads(out.read_text())
    if "approach_per_clip" not in saved:
        raise ValueError(f"{out} predates the closest-approach table: run once without --tasks-only")
    blocks = saved["markdown"].strip().split("\n\n")  # the tables, then the footnote
    rest = blocks[-1].split(" validation clips", 1)[1]
    tables = [task_table(saved["followed_per_clip"], saved["tasks"]),
              approach_table(saved["approach_per_clip"], saved["followed_per_clip"], saved["tasks"])]
    saved["markdown"] = "\n\n".join([*blocks[:2], *("\n".join(t) for t in tables), *blocks[4:-1],  # the last frame
                                     f"{FOOTNOTE} {saved['clips']} validation clips{rest}"]) + "\n"
    out.write_text(json.dumps(saved, indent=1))
    out.with_suffix(".md").write_text(saved["markdown"])
    return saved["markdown"]


def _references(clips, episodes, parts, vae) -> tuple[dict, dict, dict, dict]:
    """The rows of the true video (ceiling), its VAE reconstruction (latent ceiling) and zero motion (floor)."""
    # what the latent grid keeps of the motion: every generation is decoded by this VAE
    reconstructed = vae_reconstructions(vae, clips.rgb.reshape(-1, *clips.rgb.shape[2:]))[0].reshape(clips.rgb.shape)
    references = {"true video (ceiling)": clips.rgb, "VAE reconstruction (latent ceiling)": reconstructed,
                  "zero motion (floor)": None}
    rows = {name: by_part(frames, clips, parts) for name, frames in references.items()}
    followed = {name: centroid_errors(frames, episodes) for name, frames in references.items()}
    approach = {name: closest_approaches(frames, episodes) for name, frames in references.items()}
    last = {name: [grade_motion(frames, episodes)] for name, frames in references.items()}
    return rows, followed, approach, last


def _grade_models(models: dict[str, list], clips, episodes, parts, vae, rows: dict, followed: dict,
                  approach: dict, last: dict, guidance: float = 1.0) -> dict:
    """One rollout per episode of every model's seeds (classifier-free guidance scale ``guidance``), graded into
    rows / followed / approach / last (the last frame's grades); the per-seed means."""
    seeds = [noise_seed(e.seed, 0) for e in episodes]
    per_seed = {}
    for name, stems in models.items():
        values, errors, closest, last[name] = [], [], [], []
        for stem in tqdm(stems, desc=name):
            video, config, _ = load_world_model(stem)
            with torch.no_grad():
                frames = generate_clips(video, vae, config.tokenizer(), clips, noise_seeds=seeds,
                                        guidance=sampling_guidance(config, guidance))
            values.append(by_part(frames, clips, parts))
            errors.append(centroid_errors(frames, episodes))
            closest.append(closest_approaches(frames, episodes))
            last[name].append(grade_motion(frames, episodes))
        per_seed[name] = [np.nanmean(v, axis=0).tolist() for v in values]
        rows[name] = np.stack(values)
        followed[name] = np.stack(errors)
        approach[name] = np.stack(closest)
    return per_seed


def _part_lines(rows: dict, parts, travel: dict) -> list[str]:
    lines = ["| row | " + " | ".join(PARTS) + " |", "|---|" + "---|" * len(PARTS),
             "| points (median travel, px) | " + " | ".join(
                 f"{sum((part == p).sum() for part in parts)} ({travel[p]:.1f})" for p in PARTS) + " |"]
    for name, values in rows.items():
        if values.ndim == 2:
            cells = [f"{np.nanmean(values[:, j]):.3f}" for j in range(len(PARTS))]
        else:  # (seeds, clips, parts): mean over clips per seed, then mean +- sd over seeds
            means = np.nanmean(values, axis=1)
            cells = [f"{means[:, j].mean():.3f}" + (f" ± {means[:, j].std(ddof=1):.3f}" if len(means) > 1 else "")
                     for j in range(len(PARTS))]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _followed_lines(followed: dict) -> list[str]:
    lines = ["| row | " + " | ".join(f"{part} {title}" for part in FOLLOWED for _, title, _ in FOLLOWED_COLUMNS)
             + " |", "|---|" + "---|" * len(FOLLOWED_COLUMNS) * len(FOLLOWED)]
    for name, seeds in followed.items():
        means = summarize_followed(seeds)  # (seeds, parts, columns)
        spread = means.std(axis=0, ddof=1) if len(means) > 1 else None
        cells = []
        for j in range(len(FOLLOWED)):
            for q, (_, _, fmt) in enumerate(FOLLOWED_COLUMNS):
                cell = fmt.format(means[:, j, q].mean())
                cells.append(cell + (f" ± {fmt.format(spread[j, q])}" if spread is not None else ""))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def motion_by_part(models: dict[str, list], clip_count: int, cache: str | Path, out: str | Path, checkpoints: Path,
                   command: str, guidance: float = SHIPPED_GUIDANCE) -> dict:
    """Grade ``models`` (row name -> checkpoint stems, one per seed; rollouts with classifier-free guidance scale
    ``guidance``) and the references on the first ``clip_count`` validation episodes; writes
    ``out/motion_by_part.json`` and ``.md``; returns the result (its "markdown" holds the four tables and the
    footnote, which names ``command``)."""
    check_guidance_scale(guidance)
    require_guidable([s for stems in models.values() for s in stems], guidance)
    start = time.perf_counter()
    build_dataset("val", clip_count, cache, workers=2, progress=False)  # a no-op when the cache has them
    dataset = open_dataset(cache, "val")
    episodes = [dataset[i] for i in range(clip_count)]
    clips = clips_from_episodes(episodes)
    parts = [track_parts(e.track_owner, clips.track_moving[i]) for i, e in enumerate(episodes)]
    largest = [np.linalg.norm(clips.tracks[i] - clips.tracks[i, :1], axis=-1).max(0) for i in range(len(clips))]
    travel = {p: float(np.median(np.concatenate([d[part == p] for d, part in zip(largest, parts)]))) for p in PARTS}
    vae = load_vae(Path(checkpoints) / "vae")
    rows, followed, approach, last = _references(clips, episodes, parts, vae)
    per_seed = _grade_models(models, clips, episodes, parts, vae, rows, followed, approach, last, guidance)
    ceiling = last["VAE reconstruction (latent ceiling)"][0]
    last_frame = {name: last_frame_summaries(grades, ceiling) for name, grades in last.items()}
    followed = {k: v if v.ndim == 4 else v[None] for k, v in followed.items()}  # (seeds, clips, parts, columns)
    approach = {k: v if v.ndim == 2 else v[None] for k, v in approach.items()}  # (seeds, clips)
    tasks = [e.task for e in episodes]
    lines = [*_part_lines(rows, parts, travel), "", *_followed_lines(followed), "", *task_table(followed, tasks), "",
             *approach_table(approach, followed, tasks), "", *last_frame_table(last_frame)]
    seconds = time.perf_counter() - start
    lines.append(f"\n{FOOTNOTE} {clip_count} validation "
                 f"clips, one rollout per clip and model (20 Heun steps{guidance_words(guidance)}), "
                 f"mean (± sd over seeds); "
                 f"`{command}` ({seconds / 60:.1f} min).")
    text = "\n".join(lines) + "\n"
    result = {"clips": clip_count, "guidance": guidance, "parts": list(PARTS), "travel_px": travel,
              "per_seed": per_seed,
              "rows": {k: np.nanmean(v, axis=-2).tolist() for k, v in rows.items()},
              "tasks": tasks, "followed_columns": [key for key, _, _ in FOLLOWED_COLUMNS],
              "followed_per_clip": {k: v.tolist() for k, v in followed.items()},
              "followed": {k: summarize_followed(v).tolist() for k, v in followed.items()},
              "approach_per_clip": {k: v.tolist() for k, v in approach.items()},
              "last_frame": last_frame,
              "markdown": text, "command": command,
              "seconds": round(seconds, 1)}
    path = Path(out) / f"{RESULT_NAME}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(stamp(result), indent=1))
    path.with_suffix(".md").write_text(text)
    return result


def motion_models(variants: list[str], extras: list[str], checkpoints: Path) -> dict[str, list[Path]]:
    """Row name -> checkpoint stems: every shipped seed of each variant ("<variant> (<n> seeds)"), then each
    ``--extra`` (``NAME=STEM[,STEM...]``, see :func:`parse_extra`)."""
    models = {f"{v} ({len(shipped_stems(v, checkpoints))} seeds)": shipped_stems(v, checkpoints) for v in variants}
    models.update(parse_extra(extra) for extra in extras)
    return models
