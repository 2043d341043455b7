"""AIDS speed on 9-frame 64x64 clips, per stage, measured side by side in one run.

    python benchmarks/aids_bench.py [--episodes 4]

Prints the mean seconds per clip of every stage and its share, for true videos of every task.
The goal in the issue is <= 0.5 s per clip on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import time
from collections import defaultdict

import numpy as np
import torch

from gem4d_lite.aids.pipeline import extract_actions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode
from gem4d_lite.world.tasks import TASKS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4, help="episodes per task")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, torch threads {torch.get_num_threads()}")
    episodes = [make_episode(t, SEED_START["test"] + 700 + i) for t in TASKS for i in range(args.episodes)]
    extract_actions(episodes[0].rgb, episodes[0].depth, episodes[0].K, episodes[0].world_T_cam[0],
                    episodes[0].instruction, episodes[0].joints[0])  # warm-up (first IK call, caches)
    stages: dict[str, list[float]] = defaultdict(list)
    totals = []
    for ep in episodes:
        start = time.perf_counter()
        result = extract_actions(ep.rgb, ep.depth, ep.K, ep.world_T_cam[0], ep.instruction, ep.joints[0])
        totals.append(time.perf_counter() - start)
        for name, seconds in result.seconds.items():
            stages[name].append(seconds)
    total = float(np.mean(totals))
    print(f"AIDS on {len(episodes)} clips ({episodes[0].num_frames} frames, {episodes[0].rgb.shape[2]}x"
          f"{episodes[0].rgb.shape[1]}): {total:.3f} s per clip (median {np.median(totals):.3f}, max {max(totals):.3f})")
    for name, values in stages.items():
        mean = float(np.mean(values))
        print(f"  {name:16s} {mean * 1000:7.1f} ms  {mean / total:6.1%}")


if __name__ == "__main__":
    main()
