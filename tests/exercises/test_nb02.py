"""Notebook 02's checks pass the model answers and reject wrong ones, on the tiny synthetic world of test_dual_flow_panel."""

import pytest
import torch

from gem4d_lite.data.clips import Clips
from gem4d_lite.exercises import nb02 as checks
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.solutions import nb02 as solutions
from gem4d_lite.train import analysis

torch.set_num_threads(1)
N, FRAMES, SIZE = 6, 3, 32
SMALL = {"hidden": 32, "depth": 3, "batch_size": 2}


@pytest.fixture(scope="module")
def clips(random_clips) -> Clips:
    return random_clips(N, FRAMES, SIZE)


@pytest.fixture(scope="module")
def vae(tiny_vae) -> TinyVAE:
    return tiny_vae(seed=0)


@pytest.fixture(scope="module")
def warmed(clips, vae):
    return analysis.warmed_objective(clips, vae, alpha=1.0, mid_block=2, steps=4, **SMALL)


def test_time_convention():
    checks.check_time_convention(solutions.exercise_0)
    with pytest.raises(AssertionError):
        checks.check_time_convention(lambda x_t, v, t: (x_t + t[:, None] * v, x_t - (1 - t[:, None]) * v))  # flipped t


def test_geometry_gradient(warmed):
    objective, batch = warmed
    checks.check_geometry_gradient(solutions.exercise_1, solutions.exercise_1_blocks, objective, batch)
    zeros = lambda o, b: {n: torch.zeros_like(p) for n, p in o.video.named_parameters()}
    with pytest.raises(AssertionError):
        checks.check_geometry_gradient(zeros, solutions.exercise_1_blocks, objective, batch)
    no_alpha = lambda o, b: {n: 3.0 * g for n, g in solutions.exercise_1(o, b).items()}  # the wrong weight
    with pytest.raises(AssertionError):
        checks.check_geometry_gradient(no_alpha, solutions.exercise_1_blocks, objective, batch)
    with pytest.raises(AssertionError):
        checks.check_geometry_gradient(solutions.exercise_1, lambda mid, depth: list(range(1, depth + 1)), objective, batch)


def test_alpha_zero(clips, vae):
    checks.check_alpha_zero(solutions.exercise_2, clips, vae, steps=4, **SMALL)
    with pytest.raises(AssertionError):
        checks.check_alpha_zero(lambda: {"geometry_norm": 0.0, "geometry_dit_learns": True}, clips, vae, steps=4, **SMALL)


def test_mask(warmed):
    objective, batch = warmed
    checks.check_mask(solutions.exercise_3, objective, batch)
    with pytest.raises(AssertionError):
        checks.check_mask(lambda n: {"smallest_blind_ratio": 0.5, "visible_at_0.95": 1}, objective, batch)
