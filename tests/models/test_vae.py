"""TinyVAE and vae_loss: shapes, latent standardization, clamping, the KL term, overfitting, bad input."""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.models.vae import TinyVAE, vae_loss

torch.set_num_threads(1)


def _images(b=4, size=16, seed=0):
    """Smooth images in [-1, 1]: per-image colored gradients plus a bright square (easy to fit)."""
    g = torch.Generator().manual_seed(seed)
    ramp = torch.linspace(-1, 1, size)
    base = torch.rand(b, 3, 1, 1, generator=g) * ramp.view(1, 1, 1, size) + \
        torch.rand(b, 3, 1, 1, generator=g) * ramp.view(1, 1, size, 1)
    images = base.clamp(-0.8, 0.8)
    for i in range(b):
        y, x = (int(v) for v in torch.randint(0, size - 6, (2,), generator=g))
        images[i, :, y : y + 6, x : x + 6] = 0.9
    return images


def _tiny_vae(seed=0):
    torch.manual_seed(seed)
    return TinyVAE(latent_channels=4, widths=(8, 8, 8))


def test_shapes_64_to_16():
    torch.manual_seed(0)
    vae = TinyVAE()
    images = torch.rand(2, 3, 64, 64) * 2 - 1
    with torch.no_grad():
        latents = vae.encode(images)
        reconstruction, mean, logvar = vae(images, noise=torch.zeros(2, 4, 16, 16))
        decoded = vae.decode(latents)
    assert latents.shape == (2, 4, 16, 16)
    assert mean.shape == logvar.shape == (2, 4, 16, 16)
    assert reconstruction.shape == decoded.shape == (2, 3, 64, 64)
    assert vae.downsample == 4 and vae.latent_channels == 4
    # with zero reparameterization noise the training pass decodes the posterior mean
    assert torch.allclose(reconstruction, vae.decode_raw(mean), atol=1e-6)


def test_reparameterization_uses_the_given_noise():
    vae = _tiny_vae()
    images = _images(2)
    with torch.no_grad():
        mean, logvar = vae.encode_distribution(images)
        noise = torch.randn_like(mean)
        reconstruction, _, _ = vae(images, noise=noise)
        expected = vae.decode_raw(mean + torch.exp(0.5 * logvar) * noise)
    assert torch.allclose(reconstruction, expected, atol=1e-6)


def test_latent_stats_standardize_the_training_latents():
    vae = _tiny_vae()
    images = torch.rand(16, 3, 16, 16) * 2 - 1
    with torch.no_grad():
        raw, _ = vae.encode_distribution(images)
        raw_mean = raw.mean(dim=(0, 2, 3))
        assert raw_mean.abs().max() > 1e-3  # the raw latents are NOT standardized already
        vae.set_latent_stats(raw)
        z = vae.encode(images)
    assert torch.allclose(vae.latent_mean, raw_mean, atol=1e-6)
    assert torch.allclose(z.mean(dim=(0, 2, 3)), torch.zeros(4), atol=1e-5)
    assert torch.allclose(z.std(dim=(0, 2, 3)), torch.ones(4), atol=1e-4)
    # decode undoes the standardization: decode(encode(x)) == decode_raw(raw mean), clamped
    with torch.no_grad():
        assert torch.allclose(vae.decode(z), vae.decode_raw(raw).clamp(-1, 1), atol=1e-5)
    # the stats are buffers, so they travel with the state dict
    state = vae.state_dict()
    assert torch.equal(state["latent_mean"], vae.latent_mean) and torch.equal(state["latent_std"], vae.latent_std)


def test_decode_is_clamped_to_unit_range():
    vae = _tiny_vae()
    with torch.no_grad():
        vae.decoder[-1].weight.mul_(50.0)
        vae.decoder[-1].bias.fill_(3.0)
        z = torch.randn(2, 4, 4, 4)
        raw = vae.decode_raw(z)
        out = vae.decode(z)
    assert raw.max() > 1.5  # the raw decoder overshoots ...
    assert out.min() >= -1.0 and out.max() <= 1.0  # ... decode does not
    assert torch.equal(out, raw.clamp(-1, 1))
    assert (out == 1.0).any()


def test_vae_loss_terms():
    images = torch.zeros(2, 3, 8, 8)
    zeros = torch.zeros(2, 4, 2, 2)
    loss, logs = vae_loss(images, images + 0.5, zeros, zeros, kl_weight=10.0)
    assert logs["kl"] == 0.0  # KL(N(0, 1) || N(0, 1)) = 0
    assert logs["mse"] == pytest.approx(0.25) and logs["l1"] == pytest.approx(0.5)
    assert loss.item() == pytest.approx(0.75)
    # mean 1, logvar 0: KL per element = 0.5 * 1 = 0.5
    loss, logs = vae_loss(images, images, torch.ones_like(zeros), zeros, kl_weight=0.1)
    assert logs["kl"] == pytest.approx(0.5) and loss.item() == pytest.approx(0.05)
    # logvar = log 2 (variance 2), mean 0: 0.5 * (2 - 1 - log 2)
    logvar = torch.full_like(zeros, torch.log(torch.tensor(2.0)).item())
    _, logs = vae_loss(images, images, zeros, logvar, kl_weight=1.0)
    assert logs["kl"] == pytest.approx(0.5 * (1.0 - torch.log(torch.tensor(2.0)).item()), abs=1e-6)


def test_overfits_four_frames():
    """60 Adam steps on 4 frames cut the reconstruction MSE by more than 5x (about 11x measured)."""
    vae = _tiny_vae()
    images = _images(4)
    noise = torch.zeros(4, 4, 4, 4)
    optimizer = torch.optim.Adam(vae.parameters(), lr=5e-3)

    def mse():
        with torch.no_grad():
            reconstruction, _, _ = vae(images, noise=noise)
        return torch.mean((reconstruction - images) ** 2).item()

    before = mse()
    for step in range(60):
        g = torch.Generator().manual_seed(step)
        reconstruction, mean, logvar = vae(images, noise=torch.randn(4, 4, 4, 4, generator=g))
        loss, _ = vae_loss(images, reconstruction, mean, logvar, kl_weight=1e-4)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = mse()
    assert after < before / 5, (before, after)


@pytest.mark.parametrize("shape", [(2, 1, 16, 16), (3, 16, 16), (2, 3, 18, 16), (2, 3, 16, 14)])
def test_bad_shapes_raise(shape):
    vae = _tiny_vae()
    with pytest.raises(ValueError, match="images|divisible"):
        vae.encode(torch.zeros(shape))
    with pytest.raises(ValueError):
        vae(torch.zeros(shape))
