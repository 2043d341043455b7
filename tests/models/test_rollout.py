"""The world model at inference (:mod:`gem4d_lite.models.world_model`): rollouts and their noise.

The rollout without the geometry branch (zero inference cost) is tested with the training job, in
tests/train/test_world_model_job.py; guidance in test_guidance.py.
"""

from __future__ import annotations

import torch

from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.video_dit import VideoDiT
from gem4d_lite.models.world_model import rollout, rollout_noise
from gem4d_lite.models.world_model_config import WorldModelConfig

torch.set_num_threads(1)

# tiny world: 16 x 16 frames -> 4 x 4 x 4 latents -> 2 x 2 patch tokens per frame, 2 future frames
FRAMES, LATENT = 2, 4
INSTRUCTIONS = ["pick up the red block", "slide the blue block to the green target"]


def _config() -> WorldModelConfig:
    return WorldModelConfig(variant="none", vocabulary=world_vocabulary(), hidden=32, depth=3, heads=4, patch=2,
                            latent_size=LATENT, num_frames=FRAMES, mid_block=1, instruction_length=12)


def _video(config: WorldModelConfig, seed=0) -> VideoDiT:
    """A video DiT moved off its (adaLN-Zero / zero final layer) init, so its outputs are non-zero."""
    torch.manual_seed(seed)
    video = config.build_video()
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in video.parameters():
            p.add_(torch.randn(p.shape, generator=g) * 0.05)
    return video


def _vae(seed=0) -> TinyVAE:
    torch.manual_seed(seed)
    return TinyVAE(latent_channels=4, widths=(8, 8, 8))


def _first_images(b=2, seed=0):
    return torch.rand(b, 3, 16, 16, generator=torch.Generator().manual_seed(seed)) * 2 - 1


def test_rollout_restores_training_mode_and_depends_on_the_instruction():
    config = _config()
    video = _video(config)
    vae = _vae()
    video.train()
    ids = config.tokenizer().encode(INSTRUCTIONS[:2])
    noise = rollout_noise([5, 5], video)  # the same noise for both clips
    frames = rollout(video, vae, _first_images(seed=1)[:1].expand(2, -1, -1, -1), ids, noise, steps=2)
    assert video.training
    assert (frames[0] - frames[1]).abs().max() > 1e-4  # only the instruction differs


def test_rollout_noise_is_per_seed_regardless_of_batch():
    video = _video(_config())
    a = rollout_noise([5, 9], video)
    assert a.shape == (2, FRAMES, 4, LATENT, LATENT)
    assert torch.equal(a[1], rollout_noise([9], video)[0])
    assert torch.equal(a[1], rollout_noise([1, 2, 9], video)[2])
    assert torch.equal(a[0], rollout_noise([7, 5, 3], video)[1])
    assert not torch.allclose(a[0], a[1])
    torch.manual_seed(123)
    assert torch.equal(rollout_noise([5], video)[0], a[0])  # the global RNG plays no part
