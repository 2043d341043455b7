"""Classifier-free guidance on the instruction: training drops instructions, sampling extrapolates."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import Clips
from gem4d_lite.data.tokenizer import PAD_ID
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.video_dit import VideoDiT
from gem4d_lite.models.world_model import (Guidance, check_guidance_scale, guided_velocity, rollout, rollout_noise,
                                          sampling_guidance)
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.world_model_job import WorldModelJob

torch.set_num_threads(1)


def _video() -> VideoDiT:
    torch.manual_seed(0)
    video = VideoDiT(4, 8, 2, patch=2, hidden=32, depth=2, heads=4, vocab_size=20, mid_block=1).eval()
    with torch.no_grad():  # leave adaLN-Zero's zero init, so that the instruction changes the output
        for p in video.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    return video


def _inputs(batch: int = 3):
    g = torch.Generator().manual_seed(1)
    return (torch.randn(batch, 2, 4, 8, 8, generator=g), torch.full((batch,), 0.5), torch.randn(batch, 4, 8, 8, generator=g),
            torch.randint(1, 20, (batch, 12), generator=g))


def test_guided_velocity_extrapolates_from_the_null_instruction():
    video = _video()
    x, t, first, ids = _inputs()
    with torch.no_grad():
        conditional = video(x, t, first, ids)
        null = video(x, t, first, torch.full_like(ids, PAD_ID))
        guided = guided_velocity(video, first, ids, Guidance(scale=2.5))(x, t)
    assert (conditional - null).abs().max() > 1e-3  # the instruction matters to this model
    torch.testing.assert_close(guided, null + 2.5 * (conditional - null), rtol=1e-5, atol=1e-5)


def test_scale_one_and_times_outside_the_interval_are_the_conditional_model_alone():
    video = _video()
    x, t, first, ids = _inputs()
    with torch.no_grad():
        conditional = video(x, t, first, ids)
        assert torch.equal(guided_velocity(video, first, ids, Guidance(scale=1.0))(x, t), conditional)
        assert torch.equal(guided_velocity(video, first, ids, Guidance(2.0, t_low=0.6, t_high=0.9))(x, t), conditional)
        assert torch.equal(guided_velocity(video, first, ids, None)(x, t), conditional)
        assert not torch.equal(guided_velocity(video, first, ids, Guidance(2.0, t_low=0.4, t_high=0.6))(x, t),
                               conditional)


def test_a_guided_rollout_differs_and_an_unguided_one_is_unchanged():
    video, vae = _video(), TinyVAE(latent_channels=4, widths=(8, 8, 8)).eval()
    first = torch.rand(2, 3, 32, 32) * 2 - 1
    ids = torch.randint(1, 20, (2, 12), generator=torch.Generator().manual_seed(2))
    noise = rollout_noise([0, 1], video)
    plain = rollout(video, vae, first, ids, noise, steps=3)
    assert torch.equal(rollout(video, vae, first, ids, noise, steps=3, guidance=Guidance()), plain)
    guided = rollout(video, vae, first, ids, noise, steps=3, guidance=Guidance(scale=2.0))
    assert guided.shape == plain.shape and (guided - plain).abs().max() > 1e-4


@pytest.mark.parametrize("bad", [dict(scale=-1.0), dict(t_low=0.7, t_high=0.2), dict(t_high=1.5)])
def test_guidance_rejects_bad_settings(bad):
    with pytest.raises(ValueError, match="guidance needs"):
        Guidance(**bad)


def _clips(n: int = 64) -> Clips:
    rng = np.random.default_rng(0)
    f, size = 3, 16
    return Clips(rgb=rng.integers(0, 256, (n, f, size, size, 3), dtype=np.uint8),
                 depth=np.ones((n, f, size, size), np.float16), moving=np.zeros((n, f, size, size), bool),
                 moved_objects=np.zeros((n, f, size, size), bool),
                 gripper=np.zeros((n, f, size, size), bool),
                 cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (n, f, 1, 1)), K=np.eye(3, dtype=np.float32),
                 tracks=np.zeros((n, f, 1, 2), np.float32), visible=np.ones((n, f, 1), bool),
                 track_moving=np.zeros((n, 1), bool), instructions=np.array(["pick up the red block"] * n),
                 tasks=np.array(["pick_up_block"] * n), seeds=np.arange(n))


def _job(dropout: float) -> WorldModelJob:
    torch.manual_seed(0)
    config = WorldModelConfig(hidden=32, depth=2, heads=4, patch=2, latent_size=4, num_frames=2,
                              vocabulary=world_vocabulary(), mid_block=1, residual=False, object_weight=0.0,
                              instruction_dropout=dropout)
    return WorldModelJob(_clips(), TinyVAE(latent_channels=4, widths=(8, 8, 8)), config)


def test_instruction_dropout_pads_about_that_share_and_leaves_the_rest_of_the_batch_alone():
    plain = _job(0.0).batch(torch.Generator().manual_seed(5), 400, torch.device("cpu"))
    dropped = _job(0.25).batch(torch.Generator().manual_seed(5), 400, torch.device("cpu"))
    for key in plain:
        if key != "ids":
            assert torch.equal(plain[key], dropped[key]), key  # the dropout is drawn after everything else
    null = (dropped["ids"] == PAD_ID).all(dim=1)
    assert not (plain["ids"] == PAD_ID).all(dim=1).any()
    assert 0.18 < null.float().mean() < 0.32
    assert torch.equal(dropped["ids"][~null], plain["ids"][~null])


def test_instruction_dropout_must_lie_in_zero_one():
    with pytest.raises(ValueError, match="instruction_dropout"):
        WorldModelConfig(instruction_dropout=1.0)


def test_sampling_guidance_is_off_at_one_and_needs_a_model_trained_with_dropout():
    vocabulary = world_vocabulary()
    plain = WorldModelConfig(variant="none", vocabulary=vocabulary)
    dropped = WorldModelConfig(variant="none", vocabulary=vocabulary, instruction_dropout=0.1)
    assert sampling_guidance(plain, 1.0) is None and sampling_guidance(dropped, 1.0) is None
    assert sampling_guidance(dropped, 2.0) == Guidance(2.0)
    with pytest.raises(ValueError, match="trained with instruction dropout"):
        sampling_guidance(plain, 2.0)
    for bad in (float("nan"), float("inf"), -0.5):
        with pytest.raises(ValueError, match="finite number >= 0"):
            check_guidance_scale(bad)
