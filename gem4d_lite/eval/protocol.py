"""The evaluation protocol of mini Table 1 (4D scene prediction) and mini Table 3 (ablations).

Paper section 4.1 on the toy world. For each held-out TEST episode (seeds disjoint from every
training and validation seed) and each world model, ``k`` rollouts are generated from
(I_0, instruction) and graded like the paper grades generated videos:

- RGB against the true frames: PSNR, SSIM (future frames 1..F-1), and FVD-lite (the Frechet
  distance in the features of the shipped video classifier, :mod:`gem4d_lite.models.video_encoder`,
  of the N generated clips against a fixed reference set of real test clips of other seeds);
- depth: the evaluation depth estimator run on the generated frames, against the true depth
  (AbsRel, delta_1, delta_2; metric, no alignment);
- points: the estimated depth back-projected with the true intrinsics, against the true point
  cloud of the same frame (Chamfer-L1, meters; every second pixel in each direction);
- tracking: the LK tracker run on the generated frames from the true frame-0 query points,
  against the exact tracks (TAP-Vid delta_avg over ground-truth-visible points, all points and
  the points that move).

Reference rows use the same graders: the ground-truth video (each grader's own ceiling), "copy
I_0" (every frame is the first one) and "zero motion" (tracking only: each point stays where it
was queried). Rollout noise is a function of (test episode, generation index) only, so every
model is sampled from the same noise and differences between rows are paired.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from gem4d_lite.checkpoints.io import read_header
from gem4d_lite.checkpoints.loaders import load_world_model
from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.eval.competence import clip_psnr, generate_clips_4d, tracking_scores
from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.metrics.depth import depth_metrics
from gem4d_lite.metrics.points import chamfer_l1
from gem4d_lite.metrics.video import frechet_distance, ssim
from gem4d_lite.models.depth_estimator import DepthEstimator
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.world_model import SHIPPED_GUIDANCE, check_guidance_scale, sampling_guidance
from gem4d_lite.models.video_encoder import VideoEncoder

CLIP_METRICS = ("psnr", "ssim", "depth_abs_rel", "depth_delta_1", "depth_delta_2", "chamfer_l1", "tracking",
                "tracking_moving")
HIGHER_IS_BETTER = {"psnr": True, "ssim": True, "fvd_lite": False, "depth_abs_rel": False, "depth_delta_1": True,
                    "depth_delta_2": True, "chamfer_l1": False, "tracking": True, "tracking_moving": True}
POINT_STRIDE = 2  # Chamfer uses every second pixel in each direction (1024 points per 64 x 64 frame)


@dataclass(frozen=True)
class ProtocolConfig:
    """episodes: graded test episodes; k: generations per episode and model; steps/method: the
    ODE sampler; reference_clips: real test clips (seeds after the graded ones) that FVD-lite
    compares against; bootstrap: resamples of the paired comparison; seed: offsets the noise;
    guidance: classifier-free guidance scale w of every rollout (1: off; other values need models
    trained with instruction dropout; default: the shipped models' SHIPPED_GUIDANCE)."""

    episodes: int = 32
    k: int = 4
    steps: int = 20
    method: str = "heun"
    reference_clips: int = 128
    bootstrap: int = 2000
    seed: int = 0
    guidance: float = SHIPPED_GUIDANCE

    def __post_init__(self):
        check_guidance_scale(self.guidance)
        for name in ("episodes", "k", "steps", "reference_clips", "bootstrap"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.episodes < 2 or self.reference_clips < 2:
            raise ValueError("FVD-lite needs at least 2 graded episodes and 2 reference clips")


@dataclass
class Graders:
    """The frozen networks the protocol grades with (never a distillation teacher)."""

    depth_estimator: DepthEstimator
    video_encoder: VideoEncoder


def require_guidable(stems: list[Path], scale: float) -> None:
    """ValueError, before any grading, when rollouts at guidance ``scale`` (not 1) would use a world model of
    ``stems`` trained without instruction dropout (``models.world_model.sampling_guidance``)."""
    if scale == 1.0:
        return
    unguided = [Path(s).name for s in stems if not read_header(s)["config"].get("instruction_dropout", 0.0) > 0]
    if unguided:
        raise ValueError(f"guidance w = {scale:g} needs world models trained with instruction dropout; "
                         f"{', '.join(unguided)} {'was' if len(unguided) == 1 else 'were'} trained without")


def guidance_words(scale: float) -> str:
    """How a table's footnote names the rollouts' guidance: '' when off (w = 1)."""
    return "" if scale == 1.0 else f", classifier-free guidance w = {scale:g}"


def noise_seed(episode_seed: int, generation: int, offset: int = 0) -> int:
    """The rollout noise seed of one (episode, generation): a function of those only, so every model
    is sampled from the same noise (``offset``: ProtocolConfig.seed / SuccessConfig.seed)."""
    return int(offset) * 1_000_003 + int(episode_seed) * 16 + generation


def noise_seeds(clips: Clips, generation: int, config: ProtocolConfig) -> list[int]:
    """The rollout noise seed of each clip for one generation index: the same for every model."""
    return [noise_seed(s, generation, config.seed) for s in clips.seeds]


@torch.no_grad()
def video_features(encoder: VideoEncoder, frames: np.ndarray, batch: int = 64) -> np.ndarray:
    """FVD-lite features (N, D) float64 of uint8 clips (N, F, H, W, 3)."""
    return torch.cat([encoder.features(to_model_images(frames[i : i + batch]))
                      for i in range(0, len(frames), batch)]).double().numpy()


@torch.no_grad()
def estimate_depth(estimator: DepthEstimator, frames: np.ndarray, batch: int = 128) -> np.ndarray:
    """Metric depth (..., H, W) float32 of uint8 frames (..., H, W, 3)."""
    flat = frames.reshape(-1, *frames.shape[-3:])
    depth = torch.cat([estimator.predict(to_model_images(flat[i : i + batch])) for i in range(0, len(flat), batch)])
    return depth.numpy().astype(np.float32).reshape(frames.shape[:-1])


def clip_chamfer(depth: np.ndarray, true_depth: np.ndarray, K: np.ndarray) -> float:
    """Mean over frames of the Chamfer-L1 (m) between back-projected depth maps (F, H, W), camera frame."""
    s = POINT_STRIDE
    values = []
    for predicted, truth in zip(depth, true_depth):
        a = depth_to_points(predicted, K)[::s, ::s].reshape(-1, 3)
        b = depth_to_points(truth, K)[::s, ::s].reshape(-1, 3)
        values.append(chamfer_l1(a[np.isfinite(a).all(-1)], b[np.isfinite(b).all(-1)]))
    return float(np.mean(values))


def grade_clips(frames: np.ndarray, clips: Clips, graders: Graders, tracking_only: bool = False,
                depth: np.ndarray | None = None) -> dict:
    """Every per-clip grade of rollouts ``frames`` (N, F, H, W, 3) uint8 (frame 0 = I_0) of ``clips``.

    Returns {metric: (N,) float64} for CLIP_METRICS (NaN where not graded) and "features" (N, D).
    ``tracking_only`` grades the tracking metrics only (frames may then be None: zero motion).
    ``depth``: (N, F, H, W) meters that the model generated itself (``tesseract``), graded in place of
    the evaluation estimator's depth of the frames.
    """
    n = len(clips)
    out = {name: np.full(n, np.nan) for name in CLIP_METRICS}
    for i in range(n):
        out["tracking"][i], out["tracking_moving"][i] = tracking_scores(
            None if frames is None else frames[i], clips.tracks[i], clips.visible[i], clips.track_moving[i],
            clips.rgb.shape[2:4])
    if tracking_only:
        return out
    for i in range(n):
        out["psnr"][i] = clip_psnr(frames[i], clips.rgb[i])
        out["ssim"][i] = np.mean([ssim(g, t, data_range=255.0) for g, t in zip(frames[i, 1:], clips.rgb[i, 1:])])
    out["features"] = video_features(graders.video_encoder, frames)
    estimated = estimate_depth(graders.depth_estimator, frames[:, 1:]) if depth is None else depth[:, 1:]
    return {**out, **depth_grades(estimated, clips)}


def depth_grades(depth: np.ndarray, clips: Clips) -> dict[str, np.ndarray]:
    """The depth columns of :func:`grade_clips` for depth (N, F-1, H, W) meters of the future frames 1..F-1."""
    true_depth = clips.depth[:, 1:].astype(np.float32)
    out = {name: np.full(len(clips), np.nan) for name in ("depth_abs_rel", "depth_delta_1", "depth_delta_2",
                                                           "chamfer_l1")}
    for i in range(len(clips)):
        d = depth_metrics(depth[i], true_depth[i])
        out["depth_abs_rel"][i], out["depth_delta_1"][i], out["depth_delta_2"][i] = (
            d["abs_rel"], d["delta_1"], d["delta_2"])
        out["chamfer_l1"][i] = clip_chamfer(depth[i], true_depth[i], clips.K)
    return out


@dataclass
class Row:
    """One table row: grades of S training seeds x K generations x N episodes.

    per_clip: {metric: (S, K, N)}; fvd_lite: (S, K), one FVD-lite per set of N clips (NaN for
    tracking-only rows); seeds: the training seeds; info: steps, training seconds, kind.
    """

    name: str
    per_clip: dict[str, np.ndarray]
    fvd_lite: np.ndarray
    seeds: list[int] = field(default_factory=lambda: [0])
    info: dict = field(default_factory=dict)

    def run_means(self, metric: str) -> np.ndarray:
        """(S, K) mean over episodes of one metric (FVD-lite: the set value itself)."""
        if metric == "fvd_lite":
            return self.fvd_lite
        values = self.per_clip[metric]
        if np.isnan(values).all():  # a metric this row does not have (zero motion has tracking only)
            return np.full(values.shape[:2], np.nan)
        return np.nanmean(values, axis=-1)

    def summary(self, metric: str) -> tuple[float, float]:
        """(mean, standard deviation over the S x K runs) of a metric; std 0 for a single run."""
        runs = self.run_means(metric).ravel()
        if np.isnan(runs).all():
            return float("nan"), float("nan")
        return float(np.nanmean(runs)), float(np.nanstd(runs, ddof=1)) if runs.size > 1 else 0.0

    def to_dict(self) -> dict:
        return {"name": self.name, "seeds": self.seeds, "info": self.info,
                "per_run": {m: self.run_means(m).tolist() for m in (*CLIP_METRICS, "fvd_lite")},
                "per_clip": {m: v.tolist() for m, v in self.per_clip.items()}}


def _row_from_grades(name: str, grades: list[list[dict]], reference: np.ndarray | None, seeds: list[int],
                     info: dict) -> Row:
    """grades[s][g] from :func:`grade_clips` -> a Row (FVD-lite of each set against ``reference``)."""
    per_clip = {m: np.array([[g[m] for g in per_seed] for per_seed in grades]) for m in CLIP_METRICS}
    fvd = np.array([[frechet_distance(g["features"], reference) if reference is not None and "features" in g
                     else np.nan for g in per_seed] for per_seed in grades])
    return Row(name, per_clip, fvd, seeds, info)


def reference_rows(clips: Clips, graders: Graders, reference: np.ndarray) -> list[Row]:
    """The ground-truth, copy-I_0 and zero-motion rows."""
    copy = np.repeat(clips.rgb[:, :1], clips.rgb.shape[1], axis=1)
    return [_row_from_grades("ground-truth video", [[grade_clips(clips.rgb, clips, graders)]], reference, [0],
                             {"kind": "ceiling"}),
            _row_from_grades("copy I_0", [[grade_clips(copy, clips, graders)]], reference, [0], {"kind": "floor"}),
            _row_from_grades("zero motion", [[grade_clips(None, clips, graders, tracking_only=True)]], None, [0],
                             {"kind": "floor"})]


OWN_DEPTH_SUFFIX = " (its own depth)"  # the extra row of a model that generates depth (``tesseract``)


def model_row(name: str, stems: list[Path], vae: TinyVAE, clips: Clips, graders: Graders, reference: np.ndarray,
              config: ProtocolConfig, progress: bool = True) -> Row:
    """Grade k rollouts per episode of every checkpoint in ``stems`` (one per training seed; ``vae``:
    the autoencoder they were trained on)."""
    return model_rows(name, stems, vae, clips, graders, reference, config, progress)[0]


def model_rows(name: str, stems: list[Path], vae: TinyVAE, clips: Clips, graders: Graders, reference: np.ndarray,
               config: ProtocolConfig, progress: bool = True) -> list[Row]:
    """:func:`model_row`, and for world models that generate depth (``tesseract``) a second row of the
    same rollouts whose depth columns grade that depth instead of the estimator's (``name`` +
    OWN_DEPTH_SUFFIX). Such a model is given each test clip's true first-frame depth."""
    grades, own_depth, seeds, steps, seconds = [], [], [], [], []
    bar = tqdm(total=len(stems) * config.k, desc=f"grading {name}", disable=not progress)
    for stem in stems:
        video, model_config, meta = load_world_model(stem)
        seeds.append(int(meta.get("loop", {}).get("seed", len(seeds))))
        steps.append(meta.get("steps"))
        seconds.append(meta.get("seconds"))
        per_seed, per_seed_own = [], []
        for g in range(config.k):
            frames, depth = generate_clips_4d(video, vae, model_config.tokenizer(), clips, steps=config.steps,
                                              method=config.method, noise_seeds=noise_seeds(clips, g, config),
                                              guidance=sampling_guidance(model_config, config.guidance))
            graded = grade_clips(frames, clips, graders)
            per_seed.append(graded)
            if depth is not None:  # the same rollouts: only the depth columns are graded again
                per_seed_own.append({**graded, **depth_grades(depth[:, 1:], clips)})
            bar.update()
        grades.append(per_seed)
        own_depth.append(per_seed_own)
    bar.close()
    info = {"kind": "model", "stems": [Path(s).name for s in stems], "train_steps": steps, "train_seconds": seconds}
    rows = [_row_from_grades(name, grades, reference, seeds, info)]
    if own_depth and all(own_depth):
        rows.append(_row_from_grades(name + OWN_DEPTH_SUFFIX, own_depth, reference, seeds,
                                     {**info, "depth_source": "generated"}))
    return rows


def bootstrap_differences(xa: np.ndarray, xb: np.ndarray, resamples: int, rng: np.random.Generator) -> list[float]:
    """Resampled mean(xa) - mean(xb) of per-clip values (S, K, N): the N episodes drawn with replacement and
    shared by both (the pairing), each array's S training seeds drawn independently."""
    n = xa.shape[-1]
    # drawn one resample at a time (episodes, a's seeds, b's seeds), so the intervals stay those of the stream
    sa, sb = xa.shape[0], xb.shape[0]
    draws = [(rng.integers(0, n, n), rng.integers(0, sa, sa), rng.integers(0, sb, sb)) for _ in range(resamples)]
    if not draws:
        return []
    episodes, seeds_a, seeds_b = (np.stack(d) for d in zip(*draws))  # (R, N), (R, S_a), (R, S_b)
    return list(_resampled_means(xa, seeds_a, episodes) - _resampled_means(xb, seeds_b, episodes))


def _resampled_means(x: np.ndarray, seeds: np.ndarray, episodes: np.ndarray, chunk: int = 256) -> np.ndarray:
    """nanmean of x (S, K, N) over each resample's seeds (R, S) x all K x episodes (R, N): (R,), in chunks of
    resamples so that the gathered (chunk, S, K, N) block stays small."""
    generations = np.arange(x.shape[1])[None, None, :, None]
    means = []
    for start in range(0, len(seeds), chunk):
        s, e = seeds[start:start + chunk], episodes[start:start + chunk]
        picked = x[s[:, :, None, None], generations, e[:, None, None, :]]  # (chunk, S, K, N)
        means.append(np.nanmean(picked.reshape(len(s), -1), axis=1))
    return np.concatenate(means)


def paired_difference(a: Row, b: Row, metric: str, resamples: int = 2000, seed: int = 0) -> dict:
    """Paired comparison of row ``a`` minus row ``b`` on the same test episodes.

    Each bootstrap resample draws the episodes with replacement (shared by both rows: the
    pairing) and, independently for each row, its training seeds with replacement; the
    statistic is the difference of the means over (seeds, generations, episodes). Returns the
    difference on the data, its 95 % percentile interval, whether the interval excludes 0 and
    ``a`` is better, and the fraction of episodes on which ``a`` is better (means over seeds and
    generations). FVD-lite is a set statistic: the interval then resamples the (seed, generation)
    sets, and is NaN when a row has a single set.
    """
    rng = np.random.default_rng(seed)
    sign = 1.0 if HIGHER_IS_BETTER[metric] else -1.0
    if metric == "fvd_lite":
        va, vb = a.fvd_lite.ravel(), b.fvd_lite.ravel()
        difference, better = float(va.mean() - vb.mean()), float("nan")
        if min(va.size, vb.size) < 2:  # one set per row: no spread to resample, no interval
            return {"difference": difference, "ci95": [float("nan"), float("nan")],
                    "fraction_of_episodes_better": better, "significant_better": False, "significant_worse": False}
        diffs = [rng.choice(va, va.size).mean() - rng.choice(vb, vb.size).mean() for _ in range(resamples)]
    else:
        xa, xb = a.per_clip[metric], b.per_clip[metric]  # (S, K, N)
        diffs = bootstrap_differences(xa, xb, resamples, rng)
        difference = float(np.nanmean(xa) - np.nanmean(xb))
        per_episode = np.nanmean(xa, axis=(0, 1)) - np.nanmean(xb, axis=(0, 1))
        better = float(np.mean(sign * per_episode[np.isfinite(per_episode)] > 0))
    low, high = (float(v) for v in np.percentile(diffs, [2.5, 97.5]))
    gain_low, gain_high = sorted((sign * low, sign * high))  # the interval of the improvement of a over b
    return {"difference": difference, "ci95": [low, high], "fraction_of_episodes_better": better,
            "significant_better": bool(gain_low > 0), "significant_worse": bool(gain_high < 0)}
