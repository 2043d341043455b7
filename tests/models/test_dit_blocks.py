"""Shared DiT pieces: shapes, zero-init, positions, patchify round-trip."""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.models.dit import (
    DiTBlock,
    FinalLayer,
    TimestepEmbedder,
    modulate,
    patchify,
    sincos_space_time_embedding,
    unpatchify,
)


def test_timestep_embedder_shape_and_distinct_times():
    emb = TimestepEmbedder(32)
    out = emb(torch.tensor([0.0, 0.5, 1.0]))
    assert out.shape == (3, 32)
    assert not torch.allclose(out[0], out[1]) and not torch.allclose(out[1], out[2])


def test_modulate_broadcasts_over_tokens():
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(2, 5, 8, generator=gen)
    shift, scale = torch.randn(2, 8, generator=gen), torch.randn(2, 8, generator=gen)
    product = x * (1 + scale[:, None])
    # addcmul may round once (a fused multiply-add, e.g. on AVX-512) where this rounds twice: they differ by an ulp
    # of the product, which is far more than the default tolerance of a sum that cancels to near 0
    tolerance = 4 * torch.finfo(torch.float32).eps * product.abs().max().item()
    torch.testing.assert_close(modulate(x, shift, scale), product + shift[:, None], rtol=0, atol=tolerance)


def test_fresh_block_is_identity_and_final_layer_is_zero():
    x, c = torch.randn(2, 6, 16), torch.randn(2, 16)
    block = DiTBlock(16, 4)
    assert torch.equal(block(x, c), x)
    assert not block.norm1.elementwise_affine
    out = FinalLayer(16, 12)(x, c)
    assert out.shape == (2, 6, 12) and torch.count_nonzero(out) == 0


def test_sincos_space_time_embedding_deterministic_and_distinct():
    a = sincos_space_time_embedding(3, 4, 4, 32)
    b = sincos_space_time_embedding(3, 4, 4, 32)
    assert a.shape == (48, 32) and a.dtype == torch.float32
    assert torch.equal(a, b)
    dist = torch.cdist(a, a) + torch.eye(48) * 1e3
    assert dist.min() > 1e-3  # every (t, y, x) position has its own code
    # channel split: first half depends on t only
    grid = a.reshape(3, 4, 4, 32)
    assert torch.equal(grid[:, 0, 0, :16], grid[:, 3, 2, :16])
    assert not torch.equal(grid[0, 0, 0, :16], grid[1, 0, 0, :16])
    with pytest.raises(ValueError, match="divisible by 8"):
        sincos_space_time_embedding(2, 2, 2, 12)


def test_patchify_round_trip_and_order():
    x = torch.randn(2, 3, 4, 8, 6)
    tokens = patchify(x, 2)
    assert tokens.shape == (2, 3 * 4 * 3, 2 * 2 * 4)
    assert torch.equal(unpatchify(tokens, 3, 4, 8, 6, 2), x)
    # token 0 is the top-left patch of frame 0; channels ordered (row, col, channel)
    assert torch.equal(tokens[0, 0].reshape(2, 2, 4), x[0, 0, :, :2, :2].permute(1, 2, 0))
    with pytest.raises(ValueError):
        patchify(x, 4)
