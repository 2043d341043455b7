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
