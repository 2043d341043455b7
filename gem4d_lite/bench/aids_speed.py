"""AIDS seconds per clip, per stage, on true held-out videos of every task."""

from __future__ import annotations

import time
from collections import defaultdict

import numpy as np

from gem4d_lite.aids.pipeline import extract_actions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS

BENCH_SEED_OFFSET = 700  # test-split seeds of the benchmark's episodes


def aids_seconds(episodes_per_task: int = 4) -> tuple[np.ndarray, dict[str, float]]:
    """(seconds per clip (N,), mean seconds of each stage) of AIDS with true depth."""
    episodes = [make_episode(t, SEED_START["test"] + BENCH_SEED_OFFSET + i) for t in TASKS
                for i in range(episodes_per_task)]
    first = episodes[0]
    extract_actions(first.rgb, first.depth, first.K, first.world_T_cam[0], first.instruction,
                    first.joints[0])  # warm-up (first IK call, caches)
    stages: dict[str, list[float]] = defaultdict(list)
    totals = []
    for ep in episodes:
        start = time.perf_counter()
        result = extract_actions(ep.rgb, ep.depth, ep.K, ep.world_T_cam[0], ep.instruction, ep.joints[0])
        totals.append(time.perf_counter() - start)
        for name, seconds in result.seconds.items():
            stages[name].append(seconds)
    return np.array(totals), {name: float(np.mean(v)) for name, v in stages.items()}
