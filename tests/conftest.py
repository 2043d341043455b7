"""Shared fixtures: small episodes, generated once per test session."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("GEM4D_LITE_QUICK", "1")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # pytest-xdist runs one worker per core (pyproject's -n auto). Each worker, and every kernel or CLI it
    # starts, gets one thread: two workers of two OpenMP threads each on two cores ran the notebooks 3-9x slower.
    os.environ["OMP_NUM_THREADS"] = "1"

from gem4d_lite.world.episode import WorldConfig, make_episode  # noqa: E402
from gem4d_lite.world.tasks import TASKS  # noqa: E402


@pytest.fixture(scope="session")
def episodes_by_task():
    """One default-config episode per task (seed 3)."""
    return {task: make_episode(task, 3) for task in TASKS}


@pytest.fixture(scope="session")
def small_config():
    return WorldConfig(num_frames=5, num_tracks=64)


RANDOM_CLIP_INSTRUCTIONS = ("pick up the red block", "reach the yellow target")


@pytest.fixture(scope="session")
def random_clips():
    """A factory of small Clips with random frames, depth and motion masks (static camera, no tracks):
    ``random_clips(n, frames, size, instructions=...)`` -> Clips; the same arrays for the same arguments."""
    import numpy as np

    from gem4d_lite.data.clips import Clips

    def make(n: int = 6, frames: int = 3, size: int = 32, instructions=RANDOM_CLIP_INSTRUCTIONS) -> Clips:
        rng = np.random.default_rng(0)
        half = size / 2
        return Clips(
            rgb=rng.integers(0, 256, (n, frames, size, size, 3), dtype=np.uint8),
            depth=rng.uniform(0.5, 2.0, (n, frames, size, size)).astype(np.float16),
            moving=rng.random((n, frames, size, size)) < 0.1,
            moved_objects=np.zeros((n, frames, size, size), bool),
            cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (n, frames, 1, 1)),
            K=np.array([[40.0, 0, half], [0, 40.0, half], [0, 0, 1]], dtype=np.float32),
            tracks=np.zeros((n, frames, 4, 2), np.float32), visible=np.ones((n, frames, 4), bool),
            track_moving=np.zeros((n, 4), bool),
            instructions=np.array([instructions[i % len(instructions)] for i in range(n)]),
            tasks=np.array(["t"] * n), seeds=np.arange(n))

    return make
