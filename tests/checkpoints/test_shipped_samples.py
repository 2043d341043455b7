"""The shipped checkpoints give the outputs they gave when this fixture was written (atol 1e-5).

A move of the code (or of a config) that changed how a checkpoint is read, built or run would change
these numbers: the VAE's latents and reconstruction, both teachers' depth, pose and features, the
evaluation depth estimator, the FVD-lite features, and rollouts of the shipped ``none`` and
``dynamic`` world models from fixed noise. Each output is stored subsampled (every 8th pixel, every
2nd latent cell) to keep the fixture small. ``python tests/checkpoints/test_shipped_samples.py``
rewrites it (only after a change that is meant to change these numbers).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from gem4d_lite.checkpoints.loaders import (depth_function, load_depth_estimator, load_teacher, load_vae,
                                            load_video_encoder, load_world_model, world_model_stem)
from gem4d_lite.data.images import to_model_images
from gem4d_lite.models.world_model import rollout, rollout_noise
from gem4d_lite.paths import tiny_data_dir
from gem4d_lite.world.episode import load_episode

FIXTURE = Path(__file__).with_name("shipped_samples.npz")
ATOL = 1e-5
EPISODES = ("pick_up_block", "slide_block_to_target")
ROLLOUT_STEPS = 4
NOISE_SEEDS = [11, 12]
PINNED = ("vae_latent", "vae_decode", "depth_estimator", "depth_function",
          *(f"teacher_{flavor}_{part}" for flavor in ("dynamic", "static") for part in ("depth", "pose", "features")),
          "video_encoder_features", "world_none_frames", "world_dynamic_frames")


@torch.no_grad()
def shipped_outputs() -> dict[str, np.ndarray]:
    """Every pinned output, subsampled; single-threaded so the sums run in one order."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        episodes = [load_episode(tiny_data_dir() / "episodes" / f"{name}.npz") for name in EPISODES]
        clip = to_model_images(np.stack([e.rgb[:9] for e in episodes]))  # (2, 9, 3, 64, 64)
        out = {}
        vae = load_vae()
        latent = vae.encode(clip[:, 0])
        out["vae_latent"] = latent[..., ::2, ::2].numpy()
        out["vae_decode"] = vae.decode(latent)[..., ::8, ::8].numpy()
        out["depth_estimator"] = load_depth_estimator().predict(clip[:, 0])[..., ::8, ::8].numpy()
        out["depth_function"] = depth_function()(episodes[0].rgb[:2])[..., ::8, ::8]
        for flavor in ("dynamic", "static"):
            teacher = load_teacher(flavor)
            prediction = teacher(clip)
            out[f"teacher_{flavor}_depth"] = prediction["depth"][..., ::8, ::8].numpy()
            out[f"teacher_{flavor}_pose"] = prediction["cam0_T_cam"].numpy()
            out[f"teacher_{flavor}_features"] = teacher.features(clip)[:, :, ::4, ::8].numpy()
        out["video_encoder_features"] = load_video_encoder().features(clip).numpy()
        for variant in ("none", "dynamic"):
            video, config, _ = load_world_model(world_model_stem(variant, 0))
            ids = config.tokenizer().encode([e.instruction for e in episodes])
            frames = rollout(video, vae, clip[:, 0], ids, rollout_noise(NOISE_SEEDS, video), steps=ROLLOUT_STEPS)
            out[f"world_{variant}_frames"] = frames[..., ::8, ::8].numpy()
        return out
    finally:
        torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def outputs() -> dict[str, np.ndarray]:
    return shipped_outputs()


@pytest.mark.slow
def test_loading_for_inference_imports_no_training_code():
    """Loading every shipped model and rolling out a world model needs models, data and checkpoints only."""
    code = ("import sys; from gem4d_lite.checkpoints import load_depth_estimator, load_teacher, load_vae, "
            "load_video_encoder, load_world_model, world_model_stem; import gem4d_lite.models.world_model; "
            "load_vae(); load_teacher('dynamic'); load_depth_estimator(); load_video_encoder(); "
            "load_world_model(world_model_stem('dynamic', 0)); "
            "print(sorted({m.split('.')[1] for m in sys.modules if m.startswith('gem4d_lite.')}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    units = set(ast.literal_eval(out))
    assert units <= {"checkpoints", "data", "models", "paths", "world", "geometry", "flow"}, units
    assert "train" not in units


def test_the_fixture_is_small_and_holds_every_pinned_output():
    assert FIXTURE.stat().st_size < 100_000
    assert sorted(np.load(FIXTURE).files) == sorted(PINNED)


@pytest.mark.parametrize("name", PINNED)
def test_a_shipped_checkpoint_gives_its_pinned_output(outputs, name):
    pinned = np.load(FIXTURE)[name]
    assert outputs[name].shape == pinned.shape
    np.testing.assert_allclose(outputs[name], pinned, rtol=0, atol=ATOL, err_msg=name)


if __name__ == "__main__":
    np.savez_compressed(FIXTURE, **{k: v.astype(np.float32) for k, v in shipped_outputs().items()})
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
