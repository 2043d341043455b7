"""Where a rollout's gripper and moved block end, and which object the gripper went for: per clip, from the
parts followed by color through the frames (:mod:`gem4d_lite.eval.part_motion`) and the target choice
(:mod:`gem4d_lite.eval.target_choice`), then summarized per task against the latent ceiling. The levers'
table (`studies.levers`) and the last-frame table of `eval.motion_by_part` both read these grades; two rows'
progress is compared clip by clip with a paired bootstrap over the validation clips (:func:`paired_progress`).
Over clips, :func:`grounding_slope` asks whether the parts end where each scene says or where the task usually
ends."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.eval.part_motion import final_miss, followed_centroids, path_progress
from gem4d_lite.eval.protocol import bootstrap_differences
from gem4d_lite.eval.target_choice import NONE, OTHER, choice_of

PARTS = ("gripper", "object")


@dataclass
class MotionGrades:
    """Per clip: progress and final-frame error (px) of the gripper and the object, that error split along and
    across the part's true path (`part_motion.final_miss`), its last position and the true one, the object lost
    in the last frame, which object the gripper went for (`eval.target_choice.CHOICES`), and the task. NaN where a
    clip has no such part (the object of a reach)."""

    progress: np.ndarray  # (N, 2) gripper, object
    final_error_px: np.ndarray  # (N, 2)
    short_px: np.ndarray  # (N, 2) along the true path: > 0 short of its end, < 0 past it
    across_px: np.ndarray  # (N, 2) unsigned, across the true path
    end_px: np.ndarray  # (N, 2, 2) where the followed part is in the last frame (u, v), NaN where lost
    true_end_px: np.ndarray  # (N, 2, 2) where it is in the true last frame
    lost: np.ndarray  # (N, 2) bool
    choice: np.ndarray  # (N,) str: "instructed", "other object" or "none"
    tasks: np.ndarray  # (N,) str


def grade_motion(frames: np.ndarray | None, episodes: list) -> MotionGrades:
    """Follow the gripper and the moved block in ``frames`` (N, F, H, W, 3) (None: zero motion, which reaches
    no object)."""
    n = len(episodes)
    progress, error, lost = np.full((n, 2), np.nan), np.full((n, 2), np.nan), np.zeros((n, 2), bool)
    short, across = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
    end, true_end = np.full((n, 2, 2), np.nan), np.full((n, 2, 2), np.nan)
    choice = np.array([NONE if frames is None else choice_of(frames[i], e) for i, e in enumerate(episodes)])
    for i, episode in enumerate(episodes):
        for name, (truth, followed) in followed_centroids(None if frames is None else frames[i], episode).items():
            j = PARTS.index(name)
            progress[i, j] = path_progress(followed, truth)
            short[i, j], across[i, j] = final_miss(followed, truth)
            lost[i, j] = bool(np.isnan(followed[-1]).any())
            end[i, j], true_end[i, j] = followed[-1], truth[-1]
            if not lost[i, j] and not np.isnan(truth[-1]).any():
                error[i, j] = float(np.linalg.norm(followed[-1] - truth[-1]))
    return MotionGrades(progress, error, short, across, end, true_end, lost, choice,
                        np.array([e.task for e in episodes]))


MIN_GROUNDING_CLIPS = 3  # a slope needs a spread of true ends


def grounding_slope(end: np.ndarray, true_end: np.ndarray, groups: np.ndarray | None = None) -> float:
    """How far a part's last position follows where the scene says it should end, over clips: the least-squares
    slope of the followed end on the true end, both centered (on each group's mean, e.g. per task), u and v
    pooled: sum (f - mean f) . (e - mean e) / sum |e - mean e|^2. 1: it ends where each scene asks; 0: at the same
    place whatever the scene (a model that has learned the task's usual motion, not where this scene's target
    is: regression to the mean). end, true_end: (N, 2) pixels (NaN rows are left out); groups: (N,) or None.
    NaN with fewer than MIN_GROUNDING_CLIPS clips in every group or no spread in the true ends."""
    keep = np.isfinite(end).all(1) & np.isfinite(true_end).all(1)
    groups = np.zeros(len(end)) if groups is None else np.asarray(groups)
    cross = spread = 0.0
    for g in np.unique(groups[keep]):
        rows = keep & (groups == g)
        if rows.sum() < MIN_GROUNDING_CLIPS:
            continue
        f, e = end[rows] - end[rows].mean(0), true_end[rows] - true_end[rows].mean(0)
        cross += float((f * e).sum())
        spread += float((e * e).sum())
    return cross / spread if spread > 0 else float("nan")


def _median(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(np.median(values)) if len(values) else float("nan")


def summarize(grades: MotionGrades, ceiling: MotionGrades) -> dict[str, dict[str, float]]:
    """Per task and over all clips: median progress (and its share of the ceiling's), median final error and its
    parts along and across the true path (`part_motion.final_miss`), how far the last position follows the scene
    (`grounding_slope`, over all clips centered per task), the share of clips with the object lost, with
    the gripper going the wrong way, going for another object of the instructed one's kind and reaching none
    (`eval.target_choice`)."""
    out = {}
    for task in ["all", *sorted(set(grades.tasks))]:
        rows = np.ones(len(grades.tasks), bool) if task == "all" else grades.tasks == task
        row = {}
        for j, part in enumerate(PARTS):
            has = np.isfinite(ceiling.progress[rows, j])
            if not has.any():
                continue
            progress = _median(grades.progress[rows, j])
            row[f"{part}_progress"] = progress
            row[f"{part}_of_ceiling"] = progress / _median(ceiling.progress[rows, j])
            row[f"{part}_final_error_px"] = _median(grades.final_error_px[rows, j])
            row[f"{part}_short_px"] = _median(grades.short_px[rows, j])
            row[f"{part}_across_px"] = _median(grades.across_px[rows, j])
            row[f"{part}_lost"] = float(grades.lost[rows, j][has].mean())
            row[f"{part}_grounding"] = grounding_slope(grades.end_px[rows, j], grades.true_end_px[rows, j],
                                                       grades.tasks[rows])
        row["gripper_wrong_way"] = float(np.nanmean(grades.progress[rows, 0] < 0))
        row["other_object"] = float(np.mean(grades.choice[rows] == OTHER))
        row["reached_none"] = float(np.mean(grades.choice[rows] == NONE))
        out[task] = row
    return out


def paired_progress(a: list[list[float]], b: list[list[float]], resamples: int = 2000, seed: int = 0) -> dict:
    """Row ``a`` minus row ``b``, per part: the mean over clips of the per-clip path progress difference, and its
    95 % paired-bootstrap interval (the clips drawn with replacement, shared by both rows). ``a``, ``b``: (N, 2)
    per-clip progress of the same N validation clips (gripper, object; NaN where a clip has no such part)."""
    xa, xb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if xa.shape != xb.shape:
        raise ValueError(f"the rows must grade the same clips, got {xa.shape} and {xb.shape}")
    out = {}
    for j, part in enumerate(PARTS):
        both = np.isfinite(xa[:, j]) & np.isfinite(xb[:, j])
        if not both.any():  # no clip graded in both rows (a reach's block, a part lost in every clip)
            out[part] = {"difference": float("nan"), "ci95": [float("nan")] * 2, "clips": 0}
            continue
        va, vb = xa[both, j][None, None], xb[both, j][None, None]  # (1 seed, 1 rollout, clips)
        diffs = bootstrap_differences(va, vb, resamples, np.random.default_rng(seed))
        low, high = (float(v) for v in np.percentile(diffs, [2.5, 97.5]))
        out[part] = {"difference": float(va.mean() - vb.mean()), "ci95": [low, high], "clips": int(both.sum())}
    return out
