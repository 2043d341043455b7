"""Toy-world speed, measured side by side in one run.

Prints: the renderer's frames/s at 64x64 and its cost relative to a bare embree cast of
the same number of primary rays (the floor any embree renderer pays), the per-stage split of
episode generation, and the wall time of building a 512-episode dataset with 2 workers.

    python benchmarks/world_bench.py [--episodes 512] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import torch

from gem4d_lite.bench.rendering import render_fps
from gem4d_lite.world import episode as episode_mod
from gem4d_lite.world.dataset import build_dataset
from gem4d_lite.world.episode import WorldConfig, make_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=512)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, torch threads {torch.get_num_threads()}")

    fps, bare = render_fps()
    print(f"rendering 64x64: {fps:7.0f} frames/s; bare embree cast of the same rays {bare:7.0f} frames/s; "
          f"renderer / bare = {bare / fps:.2f}x the cost")

    episode_mod.STAGE_SECONDS.clear()
    start = time.perf_counter()
    n = 16
    for i in range(n):
        make_episode(("reach_target", "pick_up_block", "slide_block_to_target", "put_block_in_bin")[i % 4], 500 + i)
    total = time.perf_counter() - start
    print(f"make_episode: {total / n * 1000:.0f} ms per 9-frame episode (1 process); split:")
    for stage, seconds in episode_mod.STAGE_SECONDS.items():
        print(f"  {stage:30s} {seconds / total:6.1%}")

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        build_dataset("train", args.episodes, tmp, WorldConfig(), workers=args.workers, progress=False)
        seconds = time.perf_counter() - start
    print(f"dataset of {args.episodes} episodes with {args.workers} workers: {seconds:.1f} s "
          f"({args.episodes * 9 / seconds:.0f} rendered frames/s end to end)")


if __name__ == "__main__":
    main()
