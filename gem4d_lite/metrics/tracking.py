"""TAP-Vid point-tracking metrics, defined exactly as the reference.

Reference: google-deepmind/tapnet, `evaluation_datasets.compute_tapvid_metrics` (the TAP-Vid
benchmark code). What is matched, point by point:

- Scale: errors are measured in pixels of a 256 x 256 image. A W x H clip is rescaled per axis,
  u * 256 / W and v * 256 / H, so one pixel of error at 64 x 64 counts as 4 pixels.
- Thresholds: 1, 2, 4, 8, 16 pixels (at 256 x 256); "within" is the strict
  `||pred - gt||^2 < thr^2`.
- Evaluated frames ("first" query mode): only frames strictly AFTER each track's query frame;
  the query frame itself and everything before it are left out (the reference assumes points are
  occluded before their first visible frame). "strided" mode: every frame except the query frame.
  The query frame is `round(t)`.
- pts_within_thr = (gt-visible AND within thr) / gt-visible, over evaluated frames, ignoring
  the predicted visibility. delta_avg (the paper's delta^vis_avg; the reference calls it
  `average_pts_within_thresh`) is the mean over the five thresholds.
- occlusion_accuracy = mean over evaluated frames of (pred_visible == gt_visible).
- jaccard_thr = TP / (gt-visible + FP), where TP = within AND gt-visible AND pred-visible and
  FP = pred-visible AND (gt-invisible OR not within); average_jaccard = mean over thresholds.
- A benchmark score is computed per video, then averaged over videos (`tapvid_metrics_batch`).
- Values are fractions in [0, 1]; the TAP-Vid and GEM-4D tables print them x100.

Where we differ from the reference in layout only: arrays are frame-major, (F, N, ...) like
`Episode.tracks`, not (N, F, ...); queries are [t, u, v] (CoTracker's order, u = column), not
[t, y, x]; we take visibility, not occlusion, flags. Numbers are identical (tested against a
transcription of the reference formula in tests/metrics/test_tracking.py).

Degenerate cases: a video with no evaluated gt-visible point has undefined pts_within / Jaccard
(the reference divides 0 by 0); we return NaN for those keys, never a made-up number, and the
batch average skips them (reporting how many videos it skipped). A NaN predicted position counts
as a miss (a comparison with NaN is False, as in the reference).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

THRESHOLDS_PX: tuple[int, ...] = (1, 2, 4, 8, 16)  # at the reference 256 x 256 scale
REFERENCE_SIZE = 256  # pixels, both axes
QUERY_MODES = ("first", "strided")


# ---------------------------------------------------------------------------------------------
# queries and the trivial floor


def query_points_first(gt_tracks: np.ndarray, gt_visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """"first"-mode queries: each track queried at its first visible frame.

    Args:
        gt_tracks: (F, N, 2) pixels (u, v).
        gt_visible: (F, N) bool.
    Returns:
        queries: (N, 3) float64 [t, u, v]; rows of never-visible tracks are NaN.
        valid: (N,) bool, True where the track is visible at least once. As in the reference
            (`sample_queries_first`), never-visible tracks are dropped from evaluation: pass
            `queries[valid]`, `gt_tracks[:, valid]`, ... (NaN rows make `tapvid_metrics` fail loudly).
    """
    gt_tracks, gt_visible = np.asarray(gt_tracks), np.asarray(gt_visible)
    if gt_tracks.ndim != 3 or gt_tracks.shape[-1] != 2:
        raise ValueError(f"gt_tracks must have shape (F, N, 2), got {gt_tracks.shape}")
    gt_visible = _as_bool(gt_visible, "gt_visible", gt_tracks.shape[:2])
    valid = gt_visible.any(axis=0)
    first = np.argmax(gt_visible, axis=0)  # first True per column (0 where none)
    n = np.arange(gt_tracks.shape[1])
    queries = np.full((gt_tracks.shape[1], 3), np.nan)
    queries[valid, 0] = first[valid]
    queries[valid, 1:] = gt_tracks[first[valid], n[valid]]
    return queries, valid


def zero_motion_tracks(queries: np.ndarray, num_frames: int) -> np.ndarray:
    """The "nothing moves" floor: every point stays at its queried pixel in every frame.

    Args:
        queries: (N, 3) [t, u, v].
        num_frames: F.
    Returns:
        (F, N, 2) float32 pixels. Score it with pred_visible all True (nothing ever disappears).
    """
    queries = np.asarray(queries, dtype=np.float64)
    if queries.ndim != 2 or queries.shape[1] != 3:
        raise ValueError(f"queries must have shape (N, 3) [t, u, v], got {queries.shape}")
    if num_frames < 1:
        raise ValueError(f"num_frames must be positive, got {num_frames}")
    return np.repeat(queries[None, :, 1:3], num_frames, axis=0).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# the metric


def evaluation_mask(query_frames: np.ndarray, num_frames: int, query_mode: str = "first") -> np.ndarray:
    """Which (frame, point) pairs are scored: (F, N) bool.

    "first": frames strictly after the query frame. "strided": all frames but the query frame.
    """
    if query_mode not in QUERY_MODES:
        raise ValueError(f"unknown query_mode {query_mode!r}; use one of {QUERY_MODES}")
    frame = np.arange(num_frames)[:, None]
    query_frames = np.asarray(query_frames)[None, :]
    return frame > query_frames if query_mode == "first" else frame != query_frames


def tapvid_metrics(
    query_points: np.ndarray,
    gt_tracks: np.ndarray,
    gt_visible: np.ndarray,
    pred_tracks: np.ndarray,
    pred_visible: np.ndarray,
    frame_size: tuple[int, int],
    query_mode: str = "first",
) -> dict[str, float]:
    """TAP-Vid metrics of one video (see the module docstring for the exact definitions).

    Args:
        query_points: (N, 3) [t, u, v]; t is a frame index (rounded), u, v pixels.
        gt_tracks, pred_tracks: (F, N, 2) pixels (u, v) in the clip's own resolution.
        gt_visible, pred_visible: (F, N) bool.
        frame_size: (W, H) of the clip in pixels; errors are rescaled to 256 x 256.
        query_mode: "first" (TAP-Vid's "query first"; what GEM-4D reports) or "strided".
    Returns:
        dict of floats in [0, 1] (NaN where undefined): delta_avg (= average_pts_within_thresh),
        pts_within_{1,2,4,8,16}, occlusion_accuracy, average_jaccard, jaccard_{1,2,4,8,16};
        and the counts num_evaluated and num_gt_visible (evaluated frame-point pairs).
    """
    q, gt, gt_vis, pred, pred_vis = _check_inputs(query_points, gt_tracks, gt_visible, pred_tracks, pred_visible)
    F = gt.shape[0]
    scale = _scale_to_reference(frame_size)
    evaluated = evaluation_mask(np.round(q[:, 0]).astype(np.int64), F, query_mode)

    with np.errstate(invalid="ignore", over="ignore"):  # NaN / inf predictions are misses
        squared_error = np.sum(np.square((pred - gt) * scale), axis=-1)  # (F, N), 256-scale pixels^2
    num_evaluated = int(evaluated.sum())
    gt_positives = int((gt_vis & evaluated).sum())

    metrics: dict[str, float] = {}
    metrics["occlusion_accuracy"] = _ratio(((pred_vis == gt_vis) & evaluated).sum(), num_evaluated)
    for thr in THRESHOLDS_PX:
        within = squared_error < thr**2  # NaN predictions compare False: a miss
        correct = within & gt_vis & evaluated
        true_positives = (correct & pred_vis).sum()
        false_positives = (pred_vis & (~gt_vis | ~within) & evaluated).sum()
        metrics[f"pts_within_{thr}"] = _ratio(correct.sum(), gt_positives)
        metrics[f"jaccard_{thr}"] = _ratio(true_positives, gt_positives + false_positives)
    metrics["delta_avg"] = float(np.mean([metrics[f"pts_within_{t}"] for t in THRESHOLDS_PX]))
    metrics["average_pts_within_thresh"] = metrics["delta_avg"]  # the reference's name
    metrics["average_jaccard"] = float(np.mean([metrics[f"jaccard_{t}"] for t in THRESHOLDS_PX]))
    metrics["num_evaluated"] = num_evaluated
    metrics["num_gt_visible"] = gt_positives
    return metrics


def mean_over_videos(per_video: Sequence[dict[str, float]]) -> dict[str, float]:
    """The benchmark score: each metric averaged over videos (each video weighs the same).

    Videos where a metric is NaN (nothing to evaluate) are skipped for that metric. Counts
    (num_evaluated, num_gt_visible) are summed; num_videos and num_videos_undefined are added.
    """
    if len(per_video) == 0:
        raise ValueError("mean_over_videos needs at least one video")
    out: dict[str, float] = {}
    for key in per_video[0]:
        values = np.array([m[key] for m in per_video], dtype=np.float64)
        if key.startswith("num_"):
            out[key] = int(values.sum())
        else:
            defined = values[~np.isnan(values)]
            out[key] = float(defined.mean()) if defined.size else float("nan")
    out["num_videos"] = len(per_video)
    out["num_videos_undefined"] = int(sum(np.isnan(m["delta_avg"]) for m in per_video))
    return out


def tapvid_metrics_batch(
    query_points: Sequence[np.ndarray],
    gt_tracks: Sequence[np.ndarray],
    gt_visible: Sequence[np.ndarray],
    pred_tracks: Sequence[np.ndarray],
    pred_visible: Sequence[np.ndarray],
    frame_size: tuple[int, int],
    query_mode: str = "first",
) -> dict[str, float]:
    """`tapvid_metrics` per video (sequences of per-video arrays; N may differ), then the mean."""
    lengths = {len(query_points), len(gt_tracks), len(gt_visible), len(pred_tracks), len(pred_visible)}
    if len(lengths) != 1:
        raise ValueError(f"every argument must hold one entry per video; got lengths {sorted(lengths)}")
    per_video = [
        tapvid_metrics(q, g, gv, p, pv, frame_size=frame_size, query_mode=query_mode)
        for q, g, gv, p, pv in zip(query_points, gt_tracks, gt_visible, pred_tracks, pred_visible)
    ]
    return mean_over_videos(per_video)


# ---------------------------------------------------------------------------------------------
# helpers


def _scale_to_reference(frame_size: tuple[int, int]) -> np.ndarray:
    """Per-axis factor (2,) from clip pixels to 256 x 256 pixels: (256 / W, 256 / H)."""
    if len(frame_size) != 2 or min(frame_size) <= 0:
        raise ValueError(f"frame_size must be (W, H) with positive sizes, got {frame_size!r}")
    width, height = frame_size
    return np.array([REFERENCE_SIZE / width, REFERENCE_SIZE / height])


def _ratio(numerator, denominator) -> float:
    return float(numerator) / float(denominator) if denominator > 0 else float("nan")


def _as_bool(array: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(array)
    if array.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {array.shape}")
    if array.dtype != bool:
        if not np.issubdtype(array.dtype, np.integer) or not np.isin(array, (0, 1)).all():
            raise ValueError(f"{name} must be bool (or 0/1 integers), got dtype {array.dtype}")
        array = array.astype(bool)
    return array


def _check_inputs(query_points, gt_tracks, gt_visible, pred_tracks, pred_visible):
    gt = np.asarray(gt_tracks, dtype=np.float64)
    if gt.ndim != 3 or gt.shape[-1] != 2:
        raise ValueError(f"gt_tracks must have shape (F, N, 2), got {gt.shape}")
    F, N = gt.shape[:2]
    pred = np.asarray(pred_tracks, dtype=np.float64)
    if pred.shape != gt.shape:
        raise ValueError(f"pred_tracks must have the shape of gt_tracks {gt.shape}, got {pred.shape}")
    gt_vis = _as_bool(gt_visible, "gt_visible", (F, N))
    pred_vis = _as_bool(pred_visible, "pred_visible", (F, N))
    q = np.asarray(query_points, dtype=np.float64)
    if q.shape != (N, 3):
        raise ValueError(f"query_points must have shape (N, 3) = ({N}, 3) [t, u, v], got {q.shape}")
    if not np.isfinite(q).all():
        bad = np.flatnonzero(~np.isfinite(q).all(axis=1))
        raise ValueError(f"query_points rows {bad[:8].tolist()} are not finite "
                         "(never-visible tracks? drop them with the `valid` mask of query_points_first)")
    t = np.round(q[:, 0])
    if (t < 0).any() or (t > F - 1).any():
        raise ValueError(f"query frames must lie in [0, {F - 1}], got range [{t.min():g}, {t.max():g}]")
    if not np.isfinite(gt[gt_vis]).all():
        raise ValueError("gt_tracks must be finite wherever gt_visible is True")
    return q, gt, gt_vis, pred, pred_vis
