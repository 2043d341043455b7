"""The LK point tracker (CoTracker3 stand-in) against the exact tracks of held-out episodes
(``gem4d-lite bench --tracker [--episodes 8] [--variants]``).

For each task, on N test-split episodes (seeds SEED_START["test"] + 100 ...), in TAP-Vid "first"
query mode at 64 x 64 (errors rescaled to 256 x 256 as the reference does), reports side by side:
the tracker's delta_avg / occlusion accuracy / average Jaccard, the same for the zero-motion floor
(every point stays where it was queried, always visible), and the tracker's milliseconds per clip (best of 3 runs).
A second table splits delta_avg by what the points lie on (table, objects, arm, gripper):
AIDS tracks gripper keypoints. Values are fractions in [0, 1] (papers print x100).
``variants`` adds rows for a few TrackerConfig alternatives (RGB LK, a larger window).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np

from gem4d_lite.aids.config import TrackerConfig
from gem4d_lite.aids.point_tracker import track_points
from gem4d_lite.metrics.tracking import mean_over_videos, query_points_first, tapvid_metrics, zero_motion_tracks
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS

GRIPPER_PARTS = ("link/hand", "link/left_finger_link", "link/right_finger_link")
GROUPS = ("table", "objects", "arm", "gripper")
VARIANTS = {
    "default": TrackerConfig(),
    "color": TrackerConfig(color=True),
    "window 17": TrackerConfig(window=17),
}


def point_group(owner: str) -> str:
    """What a track point lies on: table, objects, arm or gripper."""
    if owner in GRIPPER_PARTS:
        return "gripper"
    if owner.startswith("link/"):
        return "arm"
    return "table" if owner == "table" else "objects"


def evaluate_episode(episode, config: TrackerConfig) -> dict:
    """TAP-Vid metrics of the tracker and of the floor on one episode, plus timing and groups."""
    queries, valid = query_points_first(episode.tracks, episode.visible)
    queries, gt, gt_visible = queries[valid], episode.tracks[:, valid], episode.visible[:, valid]
    size = (episode.rgb.shape[2], episode.rgb.shape[1])
    seconds = []
    for _ in range(3):  # best of 3: the machine may be busy with other work
        start = time.perf_counter()
        result = track_points(episode.rgb, queries, config)
        seconds.append(time.perf_counter() - start)
    tracker = tapvid_metrics(queries, gt, gt_visible, result.tracks, result.visible, frame_size=size)
    floor = tapvid_metrics(queries, gt, gt_visible, zero_motion_tracks(queries, len(gt)),
                           np.ones_like(gt_visible), frame_size=size)
    groups = np.array([point_group(str(o)) for o in episode.track_owner[valid]])
    by_group = {}
    for g in GROUPS:
        m = groups == g
        if m.any():
            args = (queries[m], gt[:, m], gt_visible[:, m])
            by_group[g] = tapvid_metrics(*args, result.tracks[:, m], result.visible[:, m], frame_size=size)
            by_group[g + "_floor"] = tapvid_metrics(*args, zero_motion_tracks(queries[m], len(gt)),
                                                    np.ones_like(gt_visible[:, m]), frame_size=size)
    return {"tracker": tracker, "floor": floor, "ms": 1000 * min(seconds), "points": int(valid.sum()),
            "groups": by_group}


def tracker_quality_lines(episodes: int = 8, variants: bool = False) -> Iterator[str]:
    """The two tables, line by line (the tracker runs as the lines are asked for)."""
    seeds = [SEED_START["test"] + 100 + i for i in range(episodes)]
    clips = {task: [make_episode(task, s) for s in seeds] for task in TASKS}
    configs = VARIANTS if variants else {"default": VARIANTS["default"]}
    track_points(clips[TASKS[0]][0].rgb, np.zeros((1, 3)))  # warm-up (OpenCV's first call)

    yield (f"TAP-Vid 'first' query mode, {episodes} episodes per task, seeds {seeds[0]}..{seeds[-1]}, "
           "64x64 scored at 256x256; values in [0, 1]")
    header = (f"{'task':24s} {'tracker':9s} {'delta_avg':>9s} {'OA':>6s} {'AJ':>6s}   "
              f"{'floor d_avg':>11s} {'OA':>6s} {'AJ':>6s}   {'ms/clip':>7s} {'points':>6s}")
    group_rows = []
    for name, config in configs.items():
        yield "\n" + header
        all_tracker, all_floor, all_ms, all_points = [], [], [], []
        for task in TASKS:
            runs = [evaluate_episode(e, config) for e in clips[task]]
            tracker = mean_over_videos([r["tracker"] for r in runs])
            floor = mean_over_videos([r["floor"] for r in runs])
            ms = float(np.median([r["ms"] for r in runs]))
            points = float(np.mean([r["points"] for r in runs]))
            all_tracker += [r["tracker"] for r in runs]
            all_floor += [r["floor"] for r in runs]
            all_ms += [r["ms"] for r in runs]
            all_points += [r["points"] for r in runs]
            yield _row(task, name, tracker, floor, ms, points)
            group_rows.append((task, name, {g: mean_over_videos([r["groups"][g] for r in runs if g in r["groups"]])
                                            for g in GROUPS + tuple(g + "_floor" for g in GROUPS)}))
        yield _row("all", name, mean_over_videos(all_tracker), mean_over_videos(all_floor),
                   float(np.median(all_ms)), float(np.mean(all_points)))

    yield (f"\ndelta_avg by what the points lie on: tracker (floor)\n{'task':24s} {'tracker':9s} "
           + " ".join(f"{g:>15s}" for g in GROUPS))
    for task, name, groups in group_rows:
        yield f"{task:24s} {name:9s} " + " ".join(
            f"{groups[g]['delta_avg']:7.3f} ({groups[g + '_floor']['delta_avg']:.3f})" for g in GROUPS)


def _row(task: str, name: str, tracker: dict, floor: dict, ms: float, points: float) -> str:
    return (f"{task:24s} {name:9s} {tracker['delta_avg']:9.3f} {tracker['occlusion_accuracy']:6.3f} "
            f"{tracker['average_jaccard']:6.3f}   {floor['delta_avg']:11.3f} {floor['occlusion_accuracy']:6.3f} "
            f"{floor['average_jaccard']:6.3f}   {ms:7.1f} {points:6.0f}")

