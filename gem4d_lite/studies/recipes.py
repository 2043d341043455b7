"""The recipes that build every shipped checkpoint, one function per model.

Each recipe reads the dataset cache (``gem4d-lite dataset`` builds it; the recipes build
what is missing), trains with :func:`gem4d_lite.train.trainer.train` and writes the
checkpoint under ``out``. :func:`rebuild_all` runs them in dependency order (VAE ->
teachers -> evaluation depth estimator -> world models) and prints the wall time of each;
``gem4d-lite train all`` calls it. Held-out numbers (VAE PSNR, teacher depth AbsRel and
pose error, ...) are computed on the VALIDATION split and stored in the checkpoint's meta.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from gem4d_lite.checkpoints.io import read_header, save_checkpoint
from gem4d_lite.checkpoints.loaders import checkpoint_dir, load_teacher, load_vae, load_world_model
from gem4d_lite.data.clips import load_clips
from gem4d_lite.data.images import to_model_images, to_uint8_images
from gem4d_lite.data.labels import clip_labels
from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.eval.competence import competence, competence_4d
from gem4d_lite.geometry.se3 import geodesic_distance
from gem4d_lite.metrics.depth import depth_metrics
from gem4d_lite.metrics.video import psnr
from gem4d_lite.models.teacher import TeacherConfig
from gem4d_lite.models.vae import VAEConfig
from gem4d_lite.models.world_model_config import TEACHER_OF, WorldModelConfig
from gem4d_lite.tiny_data import write_manifest
from gem4d_lite.train.geometry_jobs import DepthEstimatorJob, TeacherJob
from gem4d_lite.train.trainer import LoopConfig, train
from gem4d_lite.train.vae_job import VAEJob
from gem4d_lite.train.video_encoder_job import VideoEncoderJob
from gem4d_lite.train.world_model_job import WorldModelJob, depth_tokens, teacher_tokens
from gem4d_lite.world.dataset import build_dataset

TRAIN_EPISODES = 1536
VAL_EPISODES = 128
STATIC_TRAIN_EPISODES = 512
STATIC_VAL_EPISODES = 32
# ``quick=True`` (a smoke run of every recipe, used by the tests): a handful of clips, 3 steps each.
QUICK_EPISODES = {"train": 8, "val": 4, "train_static": 4, "val_static": 2}
QUICK_STEPS = 3
QUICK_BATCH = 2  # clips (frames for the VAE) per step of a smoke run: it checks the plumbing, not the learning
QUICK_SAMPLER_STEPS = 2  # Heun steps of a smoke run's validation rollouts


def batch_for(batch_size: int, quick: bool) -> int:
    """The recipe's batch size, or the smoke run's."""
    return QUICK_BATCH if quick else batch_size


def episode_count(split: str, static: bool = False, quick: bool = False) -> int:
    """Episodes of a split that the recipes use (``quick``: the smoke-run sizes)."""
    key = f"{split}_static" if static else split
    if quick:
        return QUICK_EPISODES[key]
    return {"train": TRAIN_EPISODES, "val": VAL_EPISODES, "train_static": STATIC_TRAIN_EPISODES,
            "val_static": STATIC_VAL_EPISODES}[key]


def _is_main_process() -> bool:
    return not torch.distributed.is_initialized() or torch.distributed.get_rank() == 0


def ensure_data(cache: str | Path, quick: bool = False, workers: int = 2, progress: bool = True) -> None:
    """Build (or reuse) the train / val splits and their static twins."""
    for split in ("train", "val"):
        for static in (False, True):
            build_dataset(split, episode_count(split, static, quick), cache, workers=workers, static=static,
                          progress=progress)


@torch.no_grad()
def vae_validation_psnr(vae, rgb: np.ndarray, batch: int = 256) -> float:
    """Mean per-frame PSNR (dB, uint8 range) of VAE reconstructions of frames (N, H, W, 3)."""
    values = []
    for start in range(0, len(rgb), batch):
        frames = rgb[start : start + batch]
        recon = to_uint8_images(vae.decode(vae.encode(to_model_images(frames))))
        values.extend(psnr(recon[i].astype(np.float64), frames[i].astype(np.float64), data_range=255.0)
                      for i in range(len(frames)))
    return float(np.mean(values))


def train_vae(cache: str | Path, out: str | Path, steps: int = 2000, batch_size: int = 16, seed: int = 0,
              quick: bool = False, progress: bool = True, device: str = "cpu") -> Path:
    """Train the tiny VAE on training frames; report reconstruction PSNR on validation frames."""
    torch.manual_seed(seed)
    train_clips = load_clips(cache, "train", count=episode_count("train", quick=quick), progress=progress)
    val_clips = load_clips(cache, "val", count=episode_count("val", quick=quick), progress=progress)
    job = VAEJob(train_clips.rgb.reshape(-1, *train_clips.rgb.shape[2:]), VAEConfig())
    loop = LoopConfig(steps=steps, batch_size=batch_for(batch_size, quick), lr=1e-3, warmup_steps=100, seed=seed,
                      progress=progress, device=device)
    result = train(job, loop, Path(cache) / "runs" / "vae", name="vae",
                   depends_on={"data": train_clips.fingerprint()})
    if not _is_main_process():  # under torchrun only rank 0 grades and ships
        return result.checkpoint
    val_frames = val_clips.rgb.reshape(-1, *val_clips.rgb.shape[2:])
    value = vae_validation_psnr(job.vae.cpu().eval(), val_frames)
    header = read_header(result.checkpoint.with_suffix(""))
    meta = {**header["meta"], "val_psnr_db": round(value, 2), "val_frames": len(val_frames)}
    return save_checkpoint(Path(out) / "vae", job.vae.state_dict(), "vae", header["config"], meta)


@torch.no_grad()
def teacher_validation(teacher, clips, batch: int = 32) -> dict[str, float]:
    """Held-out accuracy of a teacher: depth AbsRel, motion-mask IoU (0 on static clips, whose true
    mask is empty: read ``predicted_moving_fraction`` there), camera rotation (deg) and translation
    (cm) errors of frames 1..F-1 relative to frame 0."""
    absrel, iou_num, iou_den, predicted_moving, pixels, rot, trans = [], 0.0, 0.0, 0.0, 0, [], []
    for start in range(0, len(clips), batch):
        part = clips.subset(slice(start, start + batch))
        pred = teacher(to_model_images(part.rgb))
        depth = pred["depth"].numpy()
        absrel.extend(depth_metrics(depth[i], part.depth[i].astype(np.float32))["abs_rel"] for i in range(len(part)))
        moving = pred["motion_logits"].numpy() > 0
        iou_num += float((moving & part.moving).sum())
        iou_den += float((moving | part.moving).sum())
        predicted_moving += float(moving.sum())
        pixels += moving.size
        poses = pred["cam0_T_cam"].numpy()[:, 1:].astype(np.float64)
        truth = part.cam0_T_cam[:, 1:].astype(np.float64)
        rot.append(np.degrees(geodesic_distance(poses[..., :3, :3], truth[..., :3, :3])).ravel())
        trans.append(100 * np.linalg.norm(poses[..., :3, 3] - truth[..., :3, 3], axis=-1).ravel())
    return {"depth_abs_rel": float(np.mean(absrel)), "motion_iou": iou_num / max(iou_den, 1.0),
            "predicted_moving_fraction": predicted_moving / max(pixels, 1),
            "rotation_error_deg": float(np.concatenate(rot).mean()),
            "translation_error_cm": float(np.concatenate(trans).mean()), "clips": len(clips)}


def train_teacher(cache: str | Path, out: str | Path, flavor: str = "dynamic", steps: int = 1500,
                  batch_size: int = 16, seed: int = 0, quick: bool = False, progress: bool = True,
                  device: str = "cpu") -> Path:
    """Train the ``dynamic`` (all training clips) or ``static`` (static twins) geometry teacher."""
    if flavor not in ("dynamic", "static"):
        raise ValueError(f"flavor must be 'dynamic' or 'static', got {flavor!r}")
    torch.manual_seed(seed)
    static = flavor == "static"
    count = episode_count("train", static, quick)
    clips = load_clips(cache, "train", static=static, count=count, progress=progress)
    job = TeacherJob(clips, TeacherConfig(flavor=flavor))
    loop = LoopConfig(steps=steps, batch_size=batch_for(batch_size, quick),
                      lr=5e-4, warmup_steps=100, weight_decay=0.01, seed=seed,
                      progress=progress, device=device)
    result = train(job, loop, Path(cache) / "runs" / f"teacher_{flavor}", name="teacher",
                   depends_on={"data": clips.fingerprint()})
    if not _is_main_process():  # under torchrun only rank 0 grades and ships
        return result.checkpoint
    teacher = job.teacher.cpu().eval()
    val = load_clips(cache, "val", count=episode_count("val", quick=quick), progress=progress)
    val_static = load_clips(cache, "val", static=True, count=episode_count("val", True, quick),
                            progress=progress)
    header = read_header(result.checkpoint.with_suffix(""))
    meta = {**header["meta"], "val": teacher_validation(teacher, val), "val_static": teacher_validation(teacher, val_static)}
    return save_checkpoint(Path(out) / f"teacher_{flavor}", teacher.state_dict(), "teacher", header["config"], meta,
                           precision="float16")


DEPTH_STEPS = 3000  # training steps of the shipped evaluation depth estimator (batch 32)
# weight of its gradient-matching loss: with it and 5x the steps of the first estimator (600 steps,
# L1 only), validation AbsRel went from 0.027 to 0.012 and AIDS on estimated depth from 2 to 12 of
# 24 validation episodes (`gem4d-lite aids-depth`)
DEPTH_GRADIENT_WEIGHT = 1.0


def train_depth_estimator(cache: str | Path, out: str | Path, steps: int = DEPTH_STEPS, batch_size: int = 32,
                          seed: int = 1, quick: bool = False, progress: bool = True, device: str = "cpu",
                          gradient_weight: float = DEPTH_GRADIENT_WEIGHT, name: str = "depth_estimator") -> Path:
    """Train the evaluation depth estimator (its own architecture and seed, never a teacher)."""
    torch.manual_seed(seed)
    clips = load_clips(cache, "train", count=episode_count("train", quick=quick), progress=progress)
    job = DepthEstimatorJob(clips, gradient_weight=gradient_weight)
    loop = LoopConfig(steps=steps, batch_size=batch_for(batch_size, quick), lr=1e-3, warmup_steps=50, seed=seed,
                      progress=progress, device=device)
    result = train(job, loop, Path(cache) / "runs" / name, name="depth_estimator",
                   depends_on={"data": clips.fingerprint()})
    if not _is_main_process():  # under torchrun only rank 0 grades and ships
        return result.checkpoint
    job.estimator.cpu()  # grade on the CPU
    val = load_clips(cache, "val", count=episode_count("val", quick=quick), progress=progress)
    frames = val.rgb.reshape(-1, *val.rgb.shape[2:])
    truth = val.depth.reshape(-1, *val.depth.shape[2:]).astype(np.float32)
    predicted = torch.cat([job.estimator.predict(to_model_images(frames[i : i + 256]))
                           for i in range(0, len(frames), 256)]).numpy()
    scores = [depth_metrics(predicted[i], truth[i]) for i in range(len(frames))]
    header = read_header(result.checkpoint.with_suffix(""))
    meta = {**header["meta"], "val": {k: float(np.mean([s[k] for s in scores])) for k in scores[0]},
            "val_frames": len(frames), "gradient_weight": gradient_weight}
    return save_checkpoint(Path(out) / name, job.estimator.state_dict(), "depth_estimator",
                           header["config"], meta, precision="float16")


def train_video_encoder(cache: str | Path, out: str | Path, steps: int = 800, batch_size: int = 32, seed: int = 2,
                        quick: bool = False, progress: bool = True, device: str = "cpu") -> Path:
    """Train the FVD-lite feature extractor (a task x color classifier); report validation accuracy."""
    torch.manual_seed(seed)
    clips = load_clips(cache, "train", count=episode_count("train", quick=quick), progress=progress)
    job = VideoEncoderJob(clips)
    loop = LoopConfig(steps=steps, batch_size=batch_for(batch_size, quick),
                      lr=1e-3, warmup_steps=50, seed=seed, progress=progress,
                      device=device, weight_decay=0.01)
    result = train(job, loop, Path(cache) / "runs" / "video_encoder", name="video_encoder",
                   depends_on={"data": clips.fingerprint()})
    if not _is_main_process():
        return result.checkpoint
    encoder = job.encoder.cpu().eval()
    val = load_clips(cache, "val", count=episode_count("val", quick=quick), progress=progress)
    with torch.no_grad():
        predicted = torch.cat([encoder(to_model_images(val.rgb[i : i + 64])).argmax(-1)
                               for i in range(0, len(val), 64)]).numpy()
    accuracy = float((predicted == clip_labels(val.tasks, val.instructions)).mean())
    header = read_header(result.checkpoint.with_suffix(""))
    meta = {**header["meta"], "val": {"accuracy": accuracy, "chance": 1.0 / 16}, "val_clips": len(val)}
    return save_checkpoint(Path(out) / "video_encoder", encoder.state_dict(), "video_encoder", header["config"],
                           meta, precision="float16")


def geometry_targets_for(variant: str, clips, checkpoints: str | Path,
                         teacher_layer: int | None = None) -> torch.Tensor | None:
    """g_0 of every clip for a variant: None (none, tesseract), patchified depth, or frozen-teacher tokens.

    ``teacher_layer``: read the teacher's tokens after this block (1-indexed) instead of its
    ``feature_layer`` (the last block); only for the teacher variants (static, dynamic, repa, gf).
    """
    if teacher_layer is not None and variant not in TEACHER_OF:
        raise ValueError(f"teacher_layer applies to the teacher variants {sorted(TEACHER_OF)}, not {variant!r}")
    if variant in ("none", "tesseract"):  # tesseract's depth channels come from the clips (WorldModelJob)
        return None
    if variant == "dep":
        return depth_tokens(clips.depth[:, 1:])
    teacher = load_teacher(Path(checkpoints) / f"teacher_{TEACHER_OF[variant]}")
    if teacher_layer is not None:
        if not 1 <= teacher_layer <= len(teacher.blocks):
            raise ValueError(f"teacher_layer must lie in [1, {len(teacher.blocks)}], got {teacher_layer}")
        teacher.feature_layer = teacher_layer
    return teacher_tokens(teacher, clips.rgb)


# the shipped world models' recipe (`train all`; tests/studies/test_shipped_recipe.py): a shipped rebuild's moves here
WORLD_EMA_DECAY = 0.999  # decay of the EMA of a world model's weights (the EMA is what ships)
WORLD_STEPS = 7954  # training steps of every shipped world model (batch 16)
# the WorldModelConfig fields that the recipe sets away from their defaults
WORLD_SETTINGS: dict = {"instruction_tokens": True, "instruction_dropout": 0.1}
WORLD_DATA = 1.0  # training episodes of every shipped world model, as a multiple of the recipe's (`episode_count`)
WORLD_SNAPSHOT_EVERY = 500  # world-model runs keep a snapshot this often (in the cache): learning curves, resume
WORLD_PRECISION = "int8"  # stored weights of the shipped world models: 3.1 MB each instead of 6.0 in float16


def world_data_settings(data: float = WORLD_DATA, quick: bool = False) -> dict:
    """The `train_world_model` keyword of a world model trained on ``data`` times the recipe's training episodes:
    ``{"train_episodes": N}``, or none for 1 (all the recipe's, its default)."""
    return {} if data == 1.0 else {"train_episodes": max(1, round(episode_count("train", quick=quick) * data))}


def train_world_model(cache: str | Path, out: str | Path, variant: str = "none", seed: int = 0,
                      steps: int = WORLD_STEPS, batch_size: int = 16, lr: float = 4e-4,
                      snapshot_every: int = WORLD_SNAPSHOT_EVERY, quick: bool = False, progress: bool = True,
                      val_clips: int = 32, name: str | None = None,
                      device: str = "cpu", train_episodes: int | None = None, teacher_layer: int | None = None,
                      ema_decay: float = WORLD_EMA_DECAY, **overrides) -> Path:
    """Train one world-model variant; grade it on validation clips beside the floors (meta["val"]).

    ``train_episodes``: train on the first N training episodes (default: the recipe's 1536; more are built first);
    ``teacher_layer``: g_0 from this teacher block instead of the last (recorded in meta);
    ``ema_decay``: decay of the weights' EMA, which is what ships;
    ``overrides``: fields of WorldModelConfig (alpha, mid_block, mask_ratio, ...), over the recipe's WORLD_SETTINGS.
    """
    name = name or f"world_{variant}_s{seed}"
    available = episode_count("train", quick=quick)
    if train_episodes is not None and not (isinstance(train_episodes, int) and train_episodes >= 1):
        raise ValueError(f"train_episodes must be an integer >= 1, got {train_episodes!r}")
    if train_episodes is not None and train_episodes > available:  # more data than the recipe's: build it
        build_dataset("train", train_episodes, cache, workers=2, progress=progress)
    clips = load_clips(cache, "train", count=train_episodes or available, progress=progress)
    vae = load_vae(Path(out) / "vae")
    config = WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                              num_frames=clips.rgb.shape[1] - 1, **{**WORLD_SETTINGS, **overrides})
    targets = geometry_targets_for(variant, clips, out, teacher_layer)
    torch.manual_seed(seed)
    job = WorldModelJob(clips, vae, config, targets)
    loop = LoopConfig(steps=steps, batch_size=batch_for(batch_size, quick), lr=lr, warmup_steps=100,
                      ema_decay=ema_decay, seed=seed, device=device, snapshot_every=snapshot_every, progress=progress)
    depends_on = {"data": clips.fingerprint(), "vae": read_header(Path(out) / "vae")["weights_sha256"]}
    if variant in TEACHER_OF:
        depends_on["teacher"] = read_header(Path(out) / f"teacher_{TEACHER_OF[variant]}")["weights_sha256"]
    result = train(job, loop, Path(cache) / "runs" / name, name="world_model", depends_on=depends_on)
    if not _is_main_process():  # under torchrun only rank 0 grades and ships
        return result.checkpoint

    header = read_header(result.checkpoint.with_suffix(""))
    video, config, _ = load_world_model(result.checkpoint.with_suffix(""))
    path = save_checkpoint(Path(out) / name, video.state_dict(), "world_model", header["config"], header["meta"],
                           precision=WORLD_PRECISION)
    video, config, _ = load_world_model(path.with_suffix(""))  # grade what ships (the stored weights)
    val = load_clips(cache, "val", count=episode_count("val", quick=quick), progress=progress).subset(slice(0, val_clips))
    heun = QUICK_SAMPLER_STEPS if quick else 20
    if video.depth_channels:  # tesseract is conditioned on the first frame's depth: its own grading
        summary = competence_4d(video, vae, config.tokenizer(), val, steps=heun)
    else:
        summary = competence(video, vae, config.tokenizer(), val, steps=heun).summary()
    recorded = {"train_episodes": len(clips) if train_episodes is not None else None, "teacher_layer": teacher_layer}
    meta = {**header["meta"], "val": summary, "val_clips": len(val),
            **{key: value for key, value in recorded.items() if value is not None}}
    return save_checkpoint(Path(out) / name, video.state_dict(), "world_model", header["config"], meta,
                           precision=WORLD_PRECISION)  # int8 rounding is idempotent: the same bytes again


WORLD_MODEL_PLAN = (("none", 0), ("dynamic", 0), ("none", 1), ("dynamic", 1), ("none", 2), ("dynamic", 2),
                    ("repa", 0), ("dep", 0), ("static", 0),
                    ("gf", 0), ("tesseract", 0))  # the paper's baselines, retrained with the set
EQUAL_COMPUTE_NAME = "world_none_eqc_s0"  # `none` trained for the wall-clock time of `dynamic`


def equal_compute_steps(out: str | Path, steps: int) -> int:
    """Steps that give `none` (seed 0) the wall-clock time that `dynamic` took for ``steps``.

    The cost ratio is read from the shipped checkpoints' headers (meta["seconds"], the training loop's
    own wall time) as the median over the seeds for which both `none` and `dynamic` exist, so one run
    slowed by a busy host does not set it. It is the measured cost of the joint objective on this machine.
    """
    ratios = []
    for none_path in sorted(Path(out).glob("world_none_s[0-9]*.safetensors")):
        dynamic_path = none_path.with_name(none_path.name.replace("world_none_", "world_dynamic_"))
        if dynamic_path.exists():
            none, dynamic = (read_header(p.with_suffix(""))["meta"]["seconds"] for p in (none_path, dynamic_path))
            ratios.append(dynamic / none)
    if not ratios:
        raise FileNotFoundError(f"{out}: no world_none_sN / world_dynamic_sN pair to measure the cost ratio from")
    return max(steps, round(steps * statistics.median(ratios)))


def rebuild_all(cache: str | Path, out: str | Path, world_steps: int = WORLD_STEPS, quick: bool = False,
                progress: bool = True, only: list[str] | None = None, device: str = "cpu",
                world_settings: dict | None = None, equal_compute: int | None = None) -> dict[str, float]:
    """Rebuild every shipped checkpoint in dependency order; prints and returns the wall time of each.

    ``quick`` runs every recipe on a handful of clips for 3 steps (a smoke run). ``only`` restricts the
    run to the named checkpoints (e.g. ``["vae", "world_none_s0"]``); the others must exist.
    ``world_settings``: train_world_model keywords for every world model (WorldModelConfig fields and
    ``ema_decay``; a recipe change being rebuilt, see studies/rebuilds.py); ``equal_compute``: the steps of the
    equal-compute `none` (default: from the wall times of the none / dynamic pairs in ``out``).
    """
    def steps(full: int) -> int:
        return QUICK_STEPS if quick else full

    world_settings = {**world_data_settings(quick=quick), **(world_settings or {})}  # the recipe's data, or theirs

    jobs: list[tuple[str, object]] = [
        ("vae", lambda: train_vae(cache, out, device=device, steps=steps(2000), quick=quick, progress=progress)),
        ("teacher_dynamic", lambda: train_teacher(cache, out, "dynamic", device=device, steps=steps(1500), quick=quick,
                                                  progress=progress)),
        ("teacher_static", lambda: train_teacher(cache, out, "static", device=device, steps=steps(1500), quick=quick,
                                                 progress=progress)),
        ("depth_estimator", lambda: train_depth_estimator(cache, out, device=device, steps=steps(DEPTH_STEPS), quick=quick,
                                                          progress=progress)),
        ("video_encoder", lambda: train_video_encoder(cache, out, device=device, steps=steps(800), quick=quick,
                                                      progress=progress)),
    ]
    for variant, seed in WORLD_MODEL_PLAN:
        # intermediate snapshots (in the cache): the learning curves, and a resume point for an interrupted rebuild
        snapshots = 0 if quick else WORLD_SNAPSHOT_EVERY
        jobs.append((f"world_{variant}_s{seed}",
                     lambda v=variant, s=seed, k=snapshots: train_world_model(
                         cache, out, v, s, steps=steps(world_steps), snapshot_every=k, quick=quick, device=device,
                         progress=progress, **(world_settings or {}))))
    # last, so that the cost ratio is the median over every none / dynamic seed pair
    jobs.append((EQUAL_COMPUTE_NAME, lambda: train_world_model(
        cache, out, "none", 0, steps=equal_compute or equal_compute_steps(out, steps(world_steps)), quick=quick,
        snapshot_every=0 if quick else WORLD_SNAPSHOT_EVERY, device=device, progress=progress,
        name=EQUAL_COMPUTE_NAME, **(world_settings or {}))))
    names = [name for name, _ in jobs]
    unknown = sorted(set(only or []) - set(names))
    if unknown:
        raise ValueError(f"unknown checkpoint names {unknown}; known: {names}")
    ensure_data(cache, quick=quick, progress=progress)
    times: dict[str, float] = {}
    log = Path(out) / "training_times.json"
    for name, job in jobs:
        if only and name not in only:
            continue
        start = time.perf_counter()
        job()
        times[name] = round(time.perf_counter() - start, 3)  # ms: a quick job can take under 0.05 s
        print(f"{name}: {times[name]:.0f} s", flush=True)
        previous = json.loads(log.read_text()) if log.exists() else {}  # after each job: a killed run keeps them
        log.write_text(json.dumps({**previous, name: times[name]}, indent=1, sort_keys=True))
    if Path(out).resolve() == checkpoint_dir().resolve():
        write_manifest()
    return times
