"""Does a rollout move the gripper and the manipulated object where the true video does?

A tracker-free check of "the instructed motion is recognizable": the image centroid of a part in
every frame, found by its color the way AIDS grounds it (`aids.segmentation.color_mask`: the gripper
is magenta, each block one palette color), against the part's TRUE centroid from the episode's
instance masks. The same follower runs on the true frames (its own ceiling), on a rollout, and the
zero-motion floor holds the frame-0 centroid still. The LK tracker cannot replace this: on the true
frames it keeps only ~16 % of the arm's points within the TAP-Vid thresholds, because the arm moves
~24 px in a clip of 9 frames (`scripts/motion_by_part.py`, 32 validation clips).

`follow_part` starts at the part's true frame-0 centroid and, in each later frame, takes the
connected component of the part's color whose centroid is nearest to the previous estimate (within
``max_jump_px``; a block can share its color with a target disk) or, for the gripper (no other part is
magenta), the largest one; a frame without one is "lost" (NaN) and the search continues from the last
estimate.
Pixels (u, v) = (column, row) as everywhere in the kit.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.aids.config import SegmentationConfig
from gem4d_lite.aids.segmentation import color_mask, components
from gem4d_lite.world.episode import Episode

MOVED_OBJECT_ROLE = "block"  # the task object the expert moves (pick up, slide, put in the bin)
MIN_TRAVEL_PX = 2.0  # a part whose true centroid ends closer than this to where it started has no path to follow


def true_centroids(instance: np.ndarray, index: int) -> np.ndarray:
    """(F, 2) pixel centroid (u, v) of instance ``index`` in each frame's id map (F, H, W); NaN where absent."""
    out = np.full((len(instance), 2), np.nan)
    for f, ids in enumerate(instance):
        rows, cols = np.nonzero(ids == index)
        if len(rows):
            out[f] = cols.mean(), rows.mean()
    return out


def follow_part(frames: np.ndarray, color: str, start_uv: np.ndarray, max_jump_px: float | None = 24.0,
                min_pixels: int = 2, config: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """(F, 2) centroid of the ``color`` component followed from ``start_uv`` (frame 0) through
    frames (F, H, W, 3) uint8; NaN in the frames where no component of at least ``min_pixels``
    lies within ``max_jump_px`` of the last estimate (``None``: the largest component, wherever it
    is). Row 0 is ``start_uv`` itself."""
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be (F, H, W, 3) uint8, got shape {frames.shape}")
    start = np.asarray(start_uv, dtype=np.float64)
    if start.shape != (2,) or not np.isfinite(start).all():
        raise ValueError(f"start_uv must be a finite (u, v) pixel, got {start_uv!r}")
    out = np.full((len(frames), 2), np.nan)
    out[0] = last = start
    for f in range(1, len(frames)):
        count, labels, sizes = components(color_mask(frames[f], color, config))
        best, best_score = None, -np.inf
        for label in range(1, count):
            if sizes[label] < min_pixels:
                continue
            rows, cols = np.nonzero(labels == label)
            centroid = np.array([cols.mean(), rows.mean()])
            distance = float(np.linalg.norm(centroid - last))
            if max_jump_px is not None and distance > max_jump_px:
                continue
            score = sizes[label] if max_jump_px is None else -distance
            if score > best_score:
                best, best_score = centroid, score
        if best is not None:
            out[f] = last = best
    return out


def followed_parts(episode: Episode) -> dict[str, tuple[str, int, float | None]]:
    """The parts to follow in an episode: name -> (color, instance index, max_jump_px): the gripper
    always (largest magenta component), the moved block when the task moves one."""
    parts = {"gripper": ("gripper", episode.instance_names.index("gripper"), None)}
    block = episode.task_objects.get(MOVED_OBJECT_ROLE)
    if block is not None:
        parts["object"] = (block.split("_", 1)[0], episode.instance_names.index(block), 24.0)
    return parts


def path_progress(followed: np.ndarray, truth: np.ndarray, min_travel_px: float = MIN_TRAVEL_PX) -> float:
    """How far along its true path a part got by the last frame: the followed displacement from
    frame 0 projected on the true one, over the true one's length (0: stood still, 1: arrived,
    < 0: went the other way). followed, truth (F, 2) pixels; NaN when the last frame is lost or not
    visible, or when the true part travels less than ``min_travel_px``."""
    path = _true_path(followed, truth, min_travel_px)
    if path is None:
        return float("nan")
    step, length = path
    return float((followed[-1] - truth[0]) @ step / length**2)


def final_miss(followed: np.ndarray, truth: np.ndarray, min_travel_px: float = MIN_TRAVEL_PX) -> tuple[float, float]:
    """The last frame's miss (truth - followed, px) split along and across the true path from frame 0 to the last
    frame: (short, across). short > 0: the part stopped short of the true end (< 0: went past it); across >= 0: how
    far to the side of the path's line it ended. followed, truth (F, 2) pixels; NaN where `path_progress` is."""
    path = _true_path(followed, truth, min_travel_px)
    if path is None:
        return float("nan"), float("nan")
    step, length = path
    miss = (truth[-1] - followed[-1]) / length
    return float(miss @ step), float(abs(miss[0] * step[1] - miss[1] * step[0]))


def _true_path(followed: np.ndarray, truth: np.ndarray, min_travel_px: float) -> tuple[np.ndarray, float] | None:
    """The true displacement (2,) from frame 0 to the last frame and its length, or None where there is no path to
    grade against: the last frame lost in ``followed``, not visible in ``truth``, or a travel under min_travel_px."""
    step = truth[-1] - truth[0]
    length = float(np.linalg.norm(step))
    if not np.isfinite(length) or length < min_travel_px or np.isnan(followed[-1]).any():
        return None
    return step, length


def followed_centroids(frames: np.ndarray | None, episode: Episode) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per followed part (`followed_parts`, when visible in I_0): (true, followed) centroids, each
    (F, 2) pixels; the followed ones found in ``frames`` (F, H, W, 3), or, with ``frames=None``,
    frame 0's true centroid held still (zero motion)."""
    out = {}
    for name, (color, index, max_jump_px) in followed_parts(episode).items():
        truth = true_centroids(episode.instance, index)
        if np.isnan(truth[0]).any():  # not visible in I_0: nothing to start from
            continue
        if frames is None:
            followed = np.repeat(truth[:1], len(truth), axis=0)
        else:
            followed = follow_part(frames, color, truth[0], max_jump_px)
        out[name] = (truth, followed)
    return out


def closest_approach_px(frames: np.ndarray | None, episode: Episode) -> float:
    """How close the gripper comes to the moved block in ``frames`` (F, H, W, 3): the smallest
    distance (pixels) between the two followed centroids over the frames where both are found
    (``None``: zero motion, frame 0's distance). A block only moves once the gripper reaches it
    (~5 px on the true frames), so a rollout whose gripper stays farther cannot move it. NaN when
    the task moves no block or the two are never found together."""
    parts = followed_centroids(frames, episode)
    if "gripper" not in parts or "object" not in parts:
        return float("nan")
    distance = np.linalg.norm(parts["gripper"][1] - parts["object"][1], axis=-1)
    return float(np.nanmin(distance)) if np.isfinite(distance).any() else float("nan")


def part_errors(frames: np.ndarray | None, episode: Episode) -> dict[str, dict[str, float]]:
    """Per part: ``error_px`` (mean over frames 1.. where both are found of |followed - true| centroid),
    ``found`` (fraction of frames 1.. where the follower found the part) and ``progress``
    (`path_progress` at the last frame) on ``frames`` (F, H, W, 3), or, with ``frames=None``, the
    zero-motion floor (frame 0's true centroid held in every frame; progress 0).
    Only frames where the part is visible in the true video count."""
    out = {}
    for name, (truth, followed) in followed_centroids(frames, episode).items():
        visible = ~np.isnan(truth[1:, 0])
        found = visible & ~np.isnan(followed[1:, 0])
        error = np.linalg.norm(followed[1:] - truth[1:], axis=-1)[found]
        out[name] = {"error_px": float(error.mean()) if len(error) else float("nan"),
                     "found": float(found.sum() / max(visible.sum(), 1)),
                     "progress": path_progress(followed, truth)}
    return out
