"""The held-out loss is the training objective itself, evaluated on any clips with fixed noise and flow times."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.models.vae import TinyVAE, encode_clips
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.heldout_loss import clip_flow_loss, heldout_markdown
from gem4d_lite.train.world_model_job import WorldModelJob

INSTRUCTIONS = ("pick up the red block", "reach the yellow target")


@pytest.fixture(scope="module")
def setting(random_clips):
    """Clips whose block moves, a tiny VAE and a trained-from-these-clips job (its residual scale set by them), with
    its video DiT moved off the zero init so that its velocity is not zero."""
    torch.manual_seed(0)
    clips = random_clips(n=5, frames=3, size=16, instructions=INSTRUCTIONS)
    clips.moved_objects[:, :, 4:8, 4:8] = True
    clips.gripper[:, :, 8:12, 0:4] = True  # exactly latent cell (2, 0) of every frame
    vae = TinyVAE(latent_channels=4, widths=(8, 8, 8))
    config = WorldModelConfig(variant="none", hidden=32, depth=2, heads=4, patch=2, latent_size=4, num_frames=2,
                              vocabulary=world_vocabulary(), object_weight=5.0, instruction_tokens=True)
    job = WorldModelJob(clips, vae, config)
    with torch.no_grad():
        for p in job.module.parameters():
            p.add_(torch.randn(p.shape, generator=torch.Generator().manual_seed(1)) * 0.05)
    return clips, vae, config, job


def test_the_heldout_loss_is_the_training_objective_with_the_same_noise(setting):
    clips, vae, config, job = setting
    latents = encode_clips(vae, clips.rgb)
    noise = torch.randn(job.latents.shape, generator=torch.Generator().manual_seed(3))
    t = torch.full((len(clips),), 0.6)
    batch = {"latents": job.latents, "first": job.first, "ids": job.ids, "t": t, "noise": noise,
             "weights": job.weights}
    with torch.no_grad():
        trained_on, _ = job.module.video_loss(batch)
    losses = clip_flow_loss(job.module.video, config, latents, clips, times=(0.6, 0.95), noise_seed=3)
    by_t = losses["objective"]
    assert by_t[0] == pytest.approx(float(trained_on), rel=1e-5)
    assert by_t[1] != pytest.approx(by_t[0])  # another flow time, another loss
    with torch.no_grad():  # the gripper's cells alone: the squared error of latent cell (2, 0), over every clip
        x_t = batch["noise"] * 0.6 + batch["latents"] * 0.4
        velocity = job.module.video(x_t, t, job.first, job.ids)
    error = ((velocity - (noise - job.latents)) ** 2)[:, :, :, 2, 0].mean()
    assert losses["gripper"][0] == pytest.approx(float(error), rel=1e-5)


def test_the_heldout_loss_does_not_depend_on_the_batching(setting):
    clips, vae, config, job = setting
    latents = encode_clips(vae, clips.rgb)
    whole = clip_flow_loss(job.module.video, config, latents, clips, noise_seed=3)
    one_by_one = clip_flow_loss(job.module.video, config, latents, clips, noise_seed=3, batch=2)
    for key in ("objective", "gripper"):
        assert np.allclose(whole[key], one_by_one[key], rtol=1e-5)


def test_the_table_names_each_runs_validation_minimum():
    rows = [{"step": s, "train": tr, "val": va, "train_gripper": 0.5, "val_gripper": 0.75}
            for s, tr, va in ((500, 2.0, 2.1), (1000, 1.0, 1.2), (1500, 0.5, 1.4))]
    table = heldout_markdown({"lever_x": rows}, clip_count=8, commands=[{"command": "gem4d-lite levers x"}])
    assert "**lever_x** (validation minimum at step 1000: 1.200)" in table
    assert "| 1500 | 0.500 | 1.400 | +0.900 | 0.500 | 0.750 |" in table
    assert table.endswith("Commands: `gem4d-lite levers x`.\n")
