"""Why does geometry distillation not help on the toy world? One-factor changes, graded on validation.

Each study changes ONE setting of the shipped recipe (the weight alpha of L_geo, the block whose
output is m_t, the mask ratio of M, the teacher block that gives g_0, the size of the training set,
and, for the pixel-only model, the training-time distribution and the width of the video DiT) and
trains one seed for the shipped number of steps. Every study and every shipped seed of ``none`` and
``dynamic`` is then graded with the Table-1 protocol (same graders, same noise per episode and
generation) on VALIDATION episodes, so the test split is never used to choose anything. The shipped
seeds' spread is the yardstick: a change matters only if its paired difference to the shipped seeds
of its own variant is outside the noise.

``gem4d-lite investigate`` trains the missing studies (into the cache; they are not shipped) and
writes ``results/investigation.md`` + ``.json``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.links import link_checkpoints
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_depth_estimator, load_vae, load_video_encoder
from gem4d_lite.checkpoints.provenance import stamp
from gem4d_lite.data.clips import load_clips
from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.eval.protocol import (Graders, ProtocolConfig, Row, model_row, paired_difference, reference_rows,
                                      video_features)
from gem4d_lite.eval.tables import COLUMNS, difference_cell, runs_cell, shipped_stems, summary_cell
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.recipes import (QUICK_STEPS, WORLD_DATA, WORLD_SETTINGS, WORLD_SNAPSHOT_EVERY, WORLD_STEPS,
                                        episode_count, train_world_model)
from gem4d_lite.world.dataset import build_dataset

STUDIES: dict[str, dict] = {
    # what limits motion learning: logit-normal(0.8, 0.8) times put only ~2 % of the steps below t = 0.3,
    # where the fine detail (a sharp gripper) forms
    "none, times logit-normal(0, 1)": {"variant": "none", "time_mean": 0.0, "time_std": 1.0},
    "dynamic, alpha 4": {"variant": "dynamic", "alpha": 4.0},
    "dynamic, m_t after block 4": {"variant": "dynamic", "mid_block": 4},
    "dynamic, mask ratio 0.75": {"variant": "dynamic", "mask_ratio": 0.75},
    # g_0 from the teacher's block 2 of 4 (after one frame-wise and one global attention) instead of its last
    "dynamic, teacher layer 2": {"variant": "dynamic", "teacher_layer": 2},
    # capacity: the shipped width is 160 (3.0 M parameters, the widest whose ten int8 world models fit
    # tiny_data); 112 (1.5 M) was the width before, 224 (5.8 M) is the next step up, ~2x the step time
    "none, width 112": {"variant": "none", "hidden": 112},
    "none, width 224": {"variant": "none", "hidden": 224},
    "dynamic, width 224": {"variant": "dynamic", "hidden": 224},
    # training length: twice the steps (the same cosine schedule, stretched); the 112-wide curves still rose at 3000
    "none, 6000 steps": {"variant": "none", "steps": 6000},
    # the lever aimed at the block: the shipped recipe weights L_vid 1 + 20 c on the latent cells a fraction c
    # of which shows a moved object (now or in I_0); in the plain mean the block is a sliver next to the orbit
    "none, plain L_vid": {"variant": "none", "object_weight": 0.0},
    "none, 1/4 of the data": {"variant": "none", "train_fraction": 0.25},
    "dynamic, 1/4 of the data": {"variant": "dynamic", "train_fraction": 0.25},
}
SHOWN = ("psnr", "ssim", "fvd_lite", "depth_abs_rel", "tracking", "tracking_moving")


def study_name(title: str) -> str:
    """Checkpoint name of a study: ``study_`` + the title's words."""
    return "study_" + "".join(c if c.isalnum() else "_" for c in title).strip("_").replace("__", "_")


def check_study_recipe(stem: Path, variant: str, settings: dict, steps: int) -> None:
    """Raise if a cached study was trained with another recipe than the study asks for today (say,
    before the shipped width changed): its config must equal WorldModelConfig(variant, **WORLD_SETTINGS,
    **settings) field by field (what `train_world_model` builds), and its step count must be ``steps``."""
    header = read_header(stem, "world_model")
    fields = {k: v for k, v in settings.items() if k != "teacher_layer"}
    expected = asdict(WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                                       **{**WORLD_SETTINGS, **fields}))
    recorded = {**asdict(WorldModelConfig.from_record(header["config"])), "steps": header["meta"].get("steps")}
    for field, value in {**expected, "steps": steps}.items():
        if recorded.get(field) != value:
            raise ValueError(f"{stem}.json: field '{field}' is {recorded.get(field)!r}, the study's recipe "
                             f"gives {value!r}; move the stale study away (or delete it) to retrain it")


def train_studies(cache: str | Path, checkpoints: Path, titles: list[str], quick: bool = False,
                  progress: bool = True) -> dict[str, Path]:
    """Train (or resume, or reuse) each study with the shipped recipe and the study's changes (a
    ``steps`` key changes the training length; ``quick``: the smoke sizes);
    returns title -> checkpoint stem under ``cache/studies`` (the VAE and teachers are linked there
    from ``checkpoints``)."""
    out = Path(cache) / "studies"
    out.mkdir(parents=True, exist_ok=True)
    link_checkpoints(checkpoints, out, ("vae", "teacher_dynamic", "teacher_static"))
    stems = {}
    for title in titles:
        settings = dict(STUDIES[title])
        variant = settings.pop("variant")
        fraction = settings.pop("train_fraction", 1.0)
        steps = settings.pop("steps", WORLD_STEPS)
        steps = QUICK_STEPS if quick else steps
        episodes = max(1, round(fraction * WORLD_DATA * episode_count("train", quick=quick)))  # the shipped recipe's
        name = study_name(title)
        if (out / f"{name}.safetensors").exists():
            check_study_recipe(out / name, variant, settings, steps)
        else:
            # snapshots every 500 steps, so that an interrupted `investigate` resumes each study where it stopped
            train_world_model(cache, out, variant, seed=0, steps=steps, name=name, snapshot_every=WORLD_SNAPSHOT_EVERY,
                              quick=quick, progress=progress, train_episodes=episodes, **settings)
        stems[title] = out / name
    return stems


DEFAULT = ProtocolConfig(episodes=64, k=1, reference_clips=64)  # the shipped run (results/investigation.md)


def investigate(cache: str | Path, out: str | Path, titles: list[str] | None = None,
                config: ProtocolConfig = DEFAULT, checkpoints: str | Path | None = None, quick: bool = False,
                progress: bool = True, command: str = "") -> dict:
    """Train the studies, grade them beside the shipped ``none`` / ``dynamic`` seeds on validation
    episodes (the first ``config.episodes``; the next ``config.reference_clips`` are FVD-lite's
    reference set). Writes investigation.md / .json under ``out``."""
    start = time.perf_counter()
    titles = list(titles or STUDIES)
    unknown = sorted(set(titles) - set(STUDIES))
    if unknown:
        raise ValueError(f"unknown studies {unknown}; known: {list(STUDIES)}")
    checkpoints = Path(checkpoints) if checkpoints else checkpoint_dir()
    studies = train_studies(cache, checkpoints, titles, quick, progress)
    build_dataset("val", config.episodes + config.reference_clips, cache, workers=2, progress=progress)
    val = load_clips(cache, "val", count=config.episodes + config.reference_clips, progress=progress)
    clips, reference_set = val.subset(slice(0, config.episodes)), val.subset(slice(config.episodes, None))
    graders = Graders(load_depth_estimator(checkpoints / "depth_estimator"),
                      load_video_encoder(checkpoints / "video_encoder"))
    vae = load_vae(checkpoints / "vae")
    reference = video_features(graders.video_encoder, reference_set.rgb)
    rows = reference_rows(clips, graders, reference)
    baselines = {v: model_row(f"{v} (shipped seeds)", shipped_stems(v, checkpoints), vae, clips, graders, reference,
                              config, progress) for v in ("none", "dynamic")}
    graded = {t: model_row(t, [stem], vae, clips, graders, reference, config, progress) for t, stem in studies.items()}
    comparisons = {}
    for title, row in graded.items():
        against = baselines[STUDIES[title]["variant"]]
        comparisons[f"{title} - {against.name}"] = {m: paired_difference(row, against, m, config.bootstrap)
                                                    for m in SHOWN}
    comparisons["dynamic - none (shipped seeds)"] = {
        m: paired_difference(baselines["dynamic"], baselines["none"], m, config.bootstrap) for m in SHOWN}
    for title in graded:  # the same change made to both variants: does geometry help under it?
        twin = title.replace("dynamic, ", "none, ", 1)
        if title.startswith("dynamic, ") and twin in graded:
            comparisons[f"{title} - {twin}"] = {m: paired_difference(graded[title], graded[twin], m, config.bootstrap)
                                                for m in SHOWN}
    all_rows = rows + list(baselines.values()) + list(graded.values())
    seconds = time.perf_counter() - start
    text = investigation_markdown(all_rows, comparisons, config, command, seconds)
    result = {"config": vars(config), "studies": {t: STUDIES[t] for t in titles}, "command": command,
              "seconds": round(seconds, 1), "validation_seeds": clips.seeds.tolist(),
              "rows": [r.to_dict() for r in all_rows], "comparisons": comparisons, "markdown": text}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "investigation.json").write_text(json.dumps(stamp(result), indent=1))
    (out / "investigation.md").write_text(text)
    return result


def investigation_markdown(rows: list[Row], comparisons: dict, config: ProtocolConfig, command: str,
                           seconds: float) -> str:
    """The graded rows and the paired differences (95 % bootstrap interval; `*`: it excludes 0)."""
    columns = [c for c in COLUMNS if c[0] in SHOWN]
    lines = ["| row | seeds x gens | " + " | ".join(title for _, title, _ in columns) + " |",
             "|" + "---|" * (len(columns) + 2)]
    for row in rows:
        lines.append(f"| {row.name} | {runs_cell(row)} | " + " | ".join(summary_cell(row, m, f) for m, _, f in columns)
                     + " |")
    lines += ["", "| paired difference | " + " | ".join(title for _, title, _ in columns) + " |",
              "|" + "---|" * (len(columns) + 1)]
    for name, by_metric in comparisons.items():
        lines.append(f"| {name} | " + " | ".join(difference_cell(by_metric[m], m, f) for m, _, f in columns) + " |")
    lines += ["", f"{config.episodes} validation episodes, k = {config.k} generations, {config.method} sampler with "
              f"{config.steps} steps, FVD-lite against {config.reference_clips} other validation clips. "
              f"Command: `{command}` ({seconds / 60:.1f} min)."]
    return "\n".join(lines) + "\n"
