"""The VAE's reconstructions (eval/vae_reconstruction.py): uint8 frames back, each with its own PSNR."""

import numpy as np
import pytest
import torch

from gem4d_lite.eval.vae_reconstruction import vae_reconstructions
from gem4d_lite.metrics.video import psnr
from gem4d_lite.models.vae import TinyVAE

torch.set_num_threads(1)


def test_vae_reconstructions_report_their_own_psnr():
    torch.manual_seed(0)
    vae = TinyVAE(latent_channels=4, widths=(8, 8, 8)).eval()
    frames = np.random.default_rng(0).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)
    recon, values = vae_reconstructions(vae, frames)
    assert recon.shape == frames.shape and recon.dtype == np.uint8
    for r, f, v in zip(recon, frames, values):
        assert v == pytest.approx(psnr(r.astype(np.float64), f.astype(np.float64), data_range=255.0))
    again, _ = vae_reconstructions(vae, frames, batch=1)  # batching does not change a frame's reconstruction
    np.testing.assert_array_equal(recon, again)
    with pytest.raises(ValueError, match="uint8"):
        vae_reconstructions(vae, frames.astype(np.float32))
