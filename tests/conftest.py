"""Shared fixtures, made once per test session: small episodes, random clips, the AIDS results of a held-out pick."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("GEM4D_LITE_QUICK", "1")
if os.environ.get("PYTEST_XDIST_WORKER"):
    # pytest-xdist runs one worker per core (pyproject's -n auto). Each worker, and every kernel or CLI it
    # starts, gets one thread: two workers of two OpenMP threads each on two cores ran the notebooks 3-9x slower.
    os.environ["OMP_NUM_THREADS"] = "1"

from gem4d_lite.aids.config import AIDSConfig  # noqa: E402
from gem4d_lite.eval.aids_study import extract_with  # noqa: E402
from gem4d_lite.eval.replay import replay_actions  # noqa: E402
from gem4d_lite.world.dataset import SEED_START  # noqa: E402
from gem4d_lite.world.episode import WorldConfig, make_episode  # noqa: E402
from gem4d_lite.world.tasks import TASKS, TaskSpec  # noqa: E402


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
            gripper=np.zeros((n, frames, size, size), bool),
            cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (n, frames, 1, 1)),
            K=np.array([[40.0, 0, half], [0, 40.0, half], [0, 0, 1]], dtype=np.float32),
            tracks=np.zeros((n, frames, 4, 2), np.float32), visible=np.ones((n, frames, 4), bool),
            track_moving=np.zeros((n, 4), bool),
            instructions=np.array([instructions[i % len(instructions)] for i in range(n)]),
            tasks=np.array(["t"] * n), seeds=np.arange(n))

    return make


@pytest.fixture(scope="session")
def tiny_vae():
    """A factory of the tests' smallest VAE (4 latent channels, widths 8, 8, 8), initialized under
    ``torch.manual_seed(seed)``, in eval mode: ``tiny_vae(seed=0)`` -> TinyVAE."""
    import torch

    from gem4d_lite.models.vae import TinyVAE

    def make(seed: int = 0) -> TinyVAE:
        torch.manual_seed(seed)
        return TinyVAE(latent_channels=4, widths=(8, 8, 8)).eval()

    return make


# The AIDS results that tests of eval/aids_study, eval/aids_readout and the viz draw: a held-out pick, extracted
# once per session at the default thresholds (`clean`) and with a tight jump threshold that makes fallback frames
# (`tight`), and the replay of `clean`'s actions.


@pytest.fixture(scope="session")
def episode():
    """A held-out pick (it has grasp candidates), as in notebook 03."""
    return make_episode("pick_up_block", SEED_START["test"] + 501)


@pytest.fixture(scope="session")
def clean(episode):
    return extract_with(episode)


@pytest.fixture(scope="session")
def tight(episode):
    """eps_t = 2 cm: the EE moves ~5 cm per frame, so correct low-kappa poses are rejected: fallback frames exist.

    kappa* and the floor are moved off their defaults (without changing any decision: every clean kappa lies
    between them) so that the views must take the drawn thresholds from `result.config`."""
    out = extract_with(episode, eps_t=0.02, kappa_star=0.95, kappa_floor=0.45)
    assert out["fallback_frames"], "expected the 2 cm jump threshold to reject some poses"
    assert out["result"].config is out["config"]
    assert (out["config"].pose.kappa_star, out["config"].pose.kappa_floor) != (AIDSConfig().pose.kappa_star,
                                                                              AIDSConfig().pose.kappa_floor)
    return out


@pytest.fixture(scope="session")
def replay_states(episode, clean):
    spec = TaskSpec(episode.task, episode.instruction, episode.task_objects)
    _, states = replay_actions(clean["result"], episode.layout(), spec, episode.joints[0], episode.gripper[0],
                               substeps=episode.config["substeps"])
    return states


def pytest_collection_modifyitems(config, items):
    """The modules that hold a test marked slow first, each module's tests kept together and in order: xdist hands
    tests out as workers free up, so a long test started last would leave the other worker idle while it finishes,
    and a module split apart would set its module fixtures up again."""
    slow_modules = {item.module.__name__ for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.module.__name__ not in slow_modules)
