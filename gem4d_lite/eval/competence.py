"""Is a world model competent? Rollouts on held-out clips against the two trivial floors.

docs/design.md §9: comparing variants means nothing until the pixel-only model beats

- the **copy-I_0 floor** (PSNR of predicting every future frame as the first one), and
- the **zero-motion floor** (TAP-Vid delta_avg of keeping every query point where it was
  queried in frame 0),

so :func:`competence` grades rollouts (I_0 + generated frames) with both metrics next to
those floors and the tracker's ceiling on the true frames. Each clip's noise comes from its
own seed (``noise_seed + clip index``) so every model sees the same noise per clip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gem4d_lite.aids.point_tracker import track_points
from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images, to_uint8_images
from gem4d_lite.data.tokenizer import WordTokenizer
from gem4d_lite.metrics.depth import depth_metrics
from gem4d_lite.metrics.tracking import tapvid_metrics, zero_motion_tracks
from gem4d_lite.metrics.video import psnr
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.video_dit import VideoDiT
from gem4d_lite.models.world_model import Guidance, rollout, rollout_4d, rollout_noise


def generate_clips(video: VideoDiT, vae: TinyVAE, tokenizer: WordTokenizer, clips: Clips, noise_seed: int = 0,
                   steps: int = 20, method: str = "heun", batch: int = 32,
                   noise_seeds: list[int] | None = None, guidance: Guidance | None = None,
                   noise_scale: float = 1.0) -> np.ndarray:
    """Rollouts of every clip: uint8 (N, F, H, W, 3) with the TRUE I_0 as frame 0.

    Clip i starts from the noise of seed ``noise_seeds[i]`` (default ``noise_seed + i``) times ``noise_scale``
    (the sampling temperature: 1 samples the model, 0 integrates from the origin); ``guidance``: classifier-free
    guidance on the instruction (default: none). A video DiT with depth channels (``tesseract``) is given each
    clip's true first-frame depth, as it is given I_0.
    """
    return generate_clips_4d(video, vae, tokenizer, clips, noise_seed, steps, method, batch, noise_seeds, guidance,
                             noise_scale)[0]


def generate_clips_4d(video: VideoDiT, vae: TinyVAE, tokenizer: WordTokenizer, clips: Clips, noise_seed: int = 0,
                      steps: int = 20, method: str = "heun", batch: int = 32, noise_seeds: list[int] | None = None,
                      guidance: Guidance | None = None, noise_scale: float = 1.0
                      ) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`generate_clips` and, for a video DiT with depth channels, its own depth: float32
    (N, F, H, W) meters with the TRUE first-frame depth as frame 0 (None for the other models)."""
    seeds = list(noise_seeds) if noise_seeds is not None else [noise_seed + i for i in range(len(clips))]
    if len(seeds) != len(clips):
        raise ValueError(f"{len(seeds)} noise seeds for {len(clips)} clips")
    if not (np.isfinite(noise_scale) and noise_scale >= 0):
        raise ValueError(f"noise_scale must be a finite number >= 0, got {noise_scale}")
    frames_out, depth_out = [], []
    for start in range(0, len(clips), batch):
        part = clips.subset(slice(start, start + batch))
        noise = rollout_noise(seeds[start : start + len(part)], video)
        if noise_scale != 1.0:  # the depth channels too (tesseract): the whole starting point of the flow
            noise = noise * noise_scale
        first, ids = to_model_images(part.rgb[:, 0]), tokenizer.encode(list(part.instructions))
        if video.depth_channels:
            first_depth = part.depth[:, 0].astype(np.float32)
            frames, depth = rollout_4d(video, vae, first, torch.from_numpy(first_depth), ids, noise, steps, method,
                                       guidance)
            depth_out.append(np.concatenate([first_depth[:, None], depth.numpy()], axis=1))
        else:
            frames = rollout(video, vae, first, ids, noise, steps, method, guidance=guidance)
        frames_out.append(np.concatenate([part.rgb[:, :1], to_uint8_images(frames)], axis=1))
    return np.concatenate(frames_out), (np.concatenate(depth_out) if depth_out else None)


def clip_psnr(frames: np.ndarray, truth: np.ndarray) -> float:
    """Mean per-frame PSNR (dB) of the future frames 1..F-1 of one clip (uint8 (F, H, W, 3))."""
    return psnr(frames[1:].astype(np.float64), truth[1:].astype(np.float64), data_range=255.0, reduction="frame_mean")


def first_frame_queries(tracks: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Queries (M, 3) [0, u, v] of the tracks visible in frame 0 and their indices (M,).

    A rollout only knows I_0, so only points seen in I_0 can be queried ("first" mode).
    """
    keep = np.flatnonzero(visible[0])
    queries = np.concatenate([np.zeros((len(keep), 1)), tracks[0, keep].astype(np.float64)], axis=1)
    return queries, keep


def _predicted_tracks(frames: np.ndarray | None, queries: np.ndarray, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """(tracks (F, Q, 2), visible (F, Q)) of the LK tracker on ``frames`` from ``queries`` (Q, 3), or
    with ``frames=None`` the zero-motion floor (every query stays put and visible)."""
    if frames is None:
        tracks = zero_motion_tracks(queries, num_frames)
        return tracks, np.ones(tracks.shape[:2], bool)
    predicted = track_points(frames, queries)
    return predicted.tracks, predicted.visible


def _delta_avg(queries, tracks, visible, predicted_tracks, predicted_visible, frame_size, rows) -> float:
    """delta_avg over the query rows ``rows`` (NaN when there are none)."""
    if len(rows) == 0:
        return float("nan")
    return tapvid_metrics(queries[rows], tracks[:, rows], visible[:, rows], predicted_tracks[:, rows],
                          predicted_visible[:, rows], frame_size)["delta_avg"]


def tracking_scores(frames: np.ndarray | None, tracks: np.ndarray, visible: np.ndarray, moving: np.ndarray,
                    frame_size: tuple[int, int]) -> tuple[float, float]:
    """TAP-Vid delta_avg (all points, points that move) of the LK tracker on ``frames``.

    frames: (F, H, W, 3) uint8, or None for the zero-motion floor (every point stays at its
    frame-0 pixel). tracks (F, P, 2) / visible (F, P): the exact tracks; moving (P,) bool;
    frame_size (H, W) sets the TAP-Vid thresholds.
    Queries are the true frame-0 positions of the points visible in frame 0. "Moving" points
    (arm, gripper, the manipulated object) are where the instructed motion shows.
    """
    queries, keep = first_frame_queries(tracks, visible)
    tracks, visible = tracks[:, keep], visible[:, keep]
    predicted_tracks, predicted_visible = _predicted_tracks(frames, queries, tracks.shape[0])
    rows_all = np.arange(len(keep))
    rows_moving = np.flatnonzero(moving[keep])
    return (_delta_avg(queries, tracks, visible, predicted_tracks, predicted_visible, frame_size, rows_all),
            _delta_avg(queries, tracks, visible, predicted_tracks, predicted_visible, frame_size, rows_moving))


PARTS = ("scene", "arm", "object")  # see tracking_by_part


def track_parts(owner: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """(P,) part of each track: ``"arm"`` (a moving point on a ``link/*`` part), ``"object"`` (a
    moving point on anything else: the manipulated object, or what it pushes), ``"scene"`` (a point
    that does not move in the world; its pixels move with the camera only). owner (P,) part names
    (``Episode.track_owner``), moving (P,) bool (``Clips.track_moving``)."""
    owner, moving = np.asarray(owner).astype(str), np.asarray(moving, dtype=bool)
    if owner.shape != moving.shape:
        raise ValueError(f"owner {owner.shape} and moving {moving.shape} must both be (P,)")
    arm = np.char.startswith(owner, "link/")
    return np.where(~moving, "scene", np.where(arm, "arm", "object"))


def tracking_by_part(frames: np.ndarray | None, tracks: np.ndarray, visible: np.ndarray, parts: np.ndarray,
                     frame_size: tuple[int, int]) -> dict[str, float]:
    """TAP-Vid delta_avg of the LK tracker on ``frames`` (None: the zero-motion floor) for each part
    of :data:`PARTS` (NaN for a part with no point visible in frame 0). parts (P,) from
    :func:`track_parts`; the other arguments as :func:`tracking_scores`."""
    queries, keep = first_frame_queries(tracks, visible)
    tracks, visible, parts = tracks[:, keep], visible[:, keep], np.asarray(parts)[keep]
    predicted_tracks, predicted_visible = _predicted_tracks(frames, queries, tracks.shape[0])
    return {part: _delta_avg(queries, tracks, visible, predicted_tracks, predicted_visible, frame_size,
                             np.flatnonzero(parts == part)) for part in PARTS}


@dataclass
class Competence:
    """Per-clip arrays (N,) and their means (``*_moving``: only the points that move; NaN for a
    clip without visible moving points, skipped in the means)."""

    psnr: np.ndarray
    tracking: np.ndarray
    tracking_moving: np.ndarray
    copy_first_psnr: np.ndarray
    zero_motion_tracking: np.ndarray
    zero_motion_tracking_moving: np.ndarray
    true_video_tracking: np.ndarray
    true_video_tracking_moving: np.ndarray

    def summary(self) -> dict[str, float]:
        return {name: float(np.nanmean(value)) for name, value in vars(self).items()}


def floors(clips: Clips) -> dict[str, np.ndarray]:
    """Per-clip floors and the tracker ceiling: copy-I_0 PSNR, zero-motion and true-video delta_avg."""
    copy = np.array([clip_psnr(np.repeat(c[:1], len(c), 0), c) for c in clips.rgb])
    zero = _scores(None, clips)
    true = _scores(clips.rgb, clips)
    return {"copy_first_psnr": copy, "zero_motion_tracking": zero[:, 0], "zero_motion_tracking_moving": zero[:, 1],
            "true_video_tracking": true[:, 0], "true_video_tracking_moving": true[:, 1]}


def _scores(frames: np.ndarray | None, clips: Clips) -> np.ndarray:
    """(N, 2) tracking_scores of every clip (frames None: the zero-motion floor)."""
    return np.array([tracking_scores(None if frames is None else frames[i], clips.tracks[i], clips.visible[i],
                                     clips.track_moving[i], clips.rgb.shape[2:4]) for i in range(len(clips))])


def competence(video: VideoDiT, vae: TinyVAE, tokenizer: WordTokenizer, clips: Clips, noise_seed: int = 0,
               steps: int = 20, method: str = "heun", floor_values: dict | None = None,
               guidance: Guidance | None = None) -> Competence:
    """Grade rollouts of ``video`` on ``clips`` (held-out) beside the floors."""
    generated = generate_clips(video, vae, tokenizer, clips, noise_seed, steps, method, guidance=guidance)
    values = floor_values or floors(clips)
    scores = _scores(generated, clips)
    return Competence(psnr=np.array([clip_psnr(g, c) for g, c in zip(generated, clips.rgb)]),
                      tracking=scores[:, 0], tracking_moving=scores[:, 1], **values)


@torch.no_grad()
def competence_4d(video, vae, tokenizer, clips, noise_seed: int = 0, steps: int = 20, batch: int = 32) -> dict:
    """:func:`competence`'s summary for a video DiT with depth channels (``tesseract``), which is given
    each clip's TRUE first-frame depth, plus the AbsRel / delta_1 of its generated depth (frames 1..F, meters)
    against the true depth (``depth_abs_rel``, ``depth_delta_1``).
    The same noise per clip as competence (seed ``noise_seed + i``; its latent channels equal theirs)."""
    generated, depths = generate_clips_4d(video, vae, tokenizer, clips, noise_seed, steps, batch=batch)
    scores = np.array([tracking_scores(g, clips.tracks[i], clips.visible[i], clips.track_moving[i], g.shape[1:3])
                       for i, g in enumerate(generated)])
    graded = Competence(psnr=np.array([clip_psnr(g, c) for g, c in zip(generated, clips.rgb)]),
                        tracking=scores[:, 0], tracking_moving=scores[:, 1], **floors(clips))
    depth_scores = [depth_metrics(d[1:], t[1:].astype(np.float32)) for d, t in zip(depths, clips.depth)]
    return {**graded.summary(), "depth_abs_rel": float(np.mean([s["abs_rel"] for s in depth_scores])),
            "depth_delta_1": float(np.mean([s["delta_1"] for s in depth_scores]))}
