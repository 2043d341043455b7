"""Toy-world speed, measured side by side in one run (``gem4d-lite bench --world``).

The renderer's frames/s at 64x64 and its cost relative to a bare embree cast of the same number of
primary rays (the floor any embree renderer pays), the per-stage split of episode generation, and the
wall time of building a dataset of ``episodes`` episodes with ``workers`` processes.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterator

import torch

from gem4d_lite.bench.rendering import render_fps
from gem4d_lite.world import episode as episode_mod
from gem4d_lite.world.dataset import build_dataset
from gem4d_lite.world.episode import WorldConfig, make_episode
from gem4d_lite.world.tasks import TASKS

EPISODES_TIMED = 16  # make_episode calls timed for the stage split (one process)


def world_speed_lines(episodes: int = 512, workers: int = 2) -> Iterator[str]:
    """The report, line by line (each measurement runs when its line is asked for)."""
    yield f"machine: {os.cpu_count()} cores, torch threads {torch.get_num_threads()}"
    fps, bare = render_fps()
    yield (f"rendering 64x64: {fps:7.0f} frames/s; bare embree cast of the same rays {bare:7.0f} frames/s; "
           f"renderer / bare = {bare / fps:.2f}x the cost")

    episode_mod.STAGE_SECONDS.clear()
    start = time.perf_counter()
    for i in range(EPISODES_TIMED):
        make_episode(TASKS[i % len(TASKS)], 500 + i)
    total = time.perf_counter() - start
    yield f"make_episode: {total / EPISODES_TIMED * 1000:.0f} ms per 9-frame episode (1 process); split:"
    for stage, seconds in episode_mod.STAGE_SECONDS.items():
        yield f"  {stage:30s} {seconds / total:6.1%}"

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        build_dataset("train", episodes, tmp, WorldConfig(), workers=workers, progress=False)
        seconds = time.perf_counter() - start
    yield (f"dataset of {episodes} episodes with {workers} workers: {seconds:.1f} s "
           f"({episodes * 9 / seconds:.0f} rendered frames/s end to end)")
