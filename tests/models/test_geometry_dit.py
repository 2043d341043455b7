"""GeometryDiT: shapes, zero init, m_t as its only scene input, gradient to the backbone, mask."""

from __future__ import annotations

import inspect

import pytest
import torch

from gem4d_lite.flow.losses import flow_matching_loss
from gem4d_lite.flow.path import interpolate
from gem4d_lite.models.geometry_dit import GeometryDiT
from gem4d_lite.models.video_dit import VideoDiT

GEO_DIM, FRAMES, TOKENS = 6, 3, 3 * 4 * 4


def _randomize_zero_init(model: torch.nn.Module) -> None:
    """Give the zero-initialized Linears small random values.

    At init the zero final layer blocks every gradient below it (and adaLN-Zero gates block
    the attention/MLP weights), so gradient-flow checks need a model that has 'trained a bit'.
    """
    with torch.no_grad():
        for p in model.parameters():
            if not p.any():
                p.normal_(0, 0.05)


def _video_inputs(seed=0, b=2):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(b, FRAMES, 4, 8, 8, generator=g),
        torch.rand(b, generator=g),
        torch.randn(b, 4, 8, 8, generator=g),
        torch.randint(0, 64, (b, 12), generator=g),
    )


def _models(depth=4, mid_block=2):
    torch.manual_seed(0)
    video = VideoDiT(4, 8, FRAMES, hidden=32, depth=depth, heads=4, mid_block=mid_block)
    geo = GeometryDiT(GEO_DIM, 32, hidden=32, depth=2, heads=4, num_tokens=TOKENS)
    return video, geo


def test_shapes_signature_and_zero_output_at_init():
    _, geo = _models()
    assert list(inspect.signature(geo.forward).parameters) == ["g_t", "t", "m_t"]
    out = geo(torch.randn(2, TOKENS, GEO_DIM), torch.rand(2), torch.randn(2, TOKENS, 32))
    assert out.shape == (2, TOKENS, GEO_DIM)
    assert torch.count_nonzero(out) == 0
    with pytest.raises(ValueError, match="m_t"):
        geo(torch.randn(2, TOKENS, GEO_DIM), torch.rand(2), torch.randn(2, TOKENS, 16))


def test_geometry_loss_reaches_backbone_only_up_to_mid_block():
    video, geo = _models(depth=4, mid_block=2)
    _randomize_zero_init(video)
    _randomize_zero_init(geo)
    x_t, t, first, ids = _video_inputs()
    _, m_t = video(x_t, t, first, ids, return_mid=True)
    g_0 = torch.randn(2, TOKENS, GEO_DIM)
    noise = torch.randn(2, TOKENS, GEO_DIM)
    g_t, mask = geo.mask_tokens(interpolate(g_0, noise, t), 0.25, torch.Generator().manual_seed(0))
    loss = flow_matching_loss(geo(g_t, t, m_t), g_0, noise, mask=mask)
    loss.backward()

    def grad_norm(module):
        return sum(p.grad.abs().sum().item() for p in module.parameters() if p.grad is not None)

    for index, block in enumerate(video.blocks, start=1):
        if index <= video.mid_block:
            assert grad_norm(block) > 0, f"block {index} got no geometry gradient"
            assert grad_norm(block.attn) > 0
        else:
            assert grad_norm(block) == 0, f"block {index} is after m_t yet got gradient"
    assert grad_norm(video.x_embedder) > 0 and grad_norm(video.t_embedder) > 0
    assert grad_norm(video.final_layer) == 0
    assert geo.mask_token.grad is not None and geo.mask_token.grad.abs().sum() > 0


def test_geometry_dit_cannot_see_pixels():
    video, geo = _models()
    _randomize_zero_init(video)
    _randomize_zero_init(geo)
    x_t, t, first, ids = _video_inputs(seed=0)
    with torch.no_grad():
        _, m_t = video(x_t, t, first, ids, return_mid=True)  # computed once, then fixed
        g_t = torch.randn(2, TOKENS, GEO_DIM)
        out_a = geo(g_t, t, m_t)
        # a different video gives a different m_t ...
        other_x, _, other_first, _ = _video_inputs(seed=1)
        _, other_m = video(other_x, t, other_first, ids, return_mid=True)
        assert not torch.allclose(other_m, m_t)
        # ... but with m_t fixed the geometry DiT's output does not move: it has no pixel input
        out_b = geo(g_t, t, m_t)
        assert torch.equal(out_a, out_b)
        # and m_t is the channel through which the scene reaches it
        assert not torch.allclose(geo(g_t, t, other_m), out_a)


@pytest.mark.parametrize("ratio", [0.0, 0.25, 0.5, 0.3, 1.0])
def test_mask_replaces_round_ratio_n_tokens(ratio):
    _, geo = _models()
    g_t = torch.randn(3, TOKENS, GEO_DIM)
    masked, mask = geo.mask_tokens(g_t, ratio, torch.Generator().manual_seed(0))
    assert mask.shape == (3, TOKENS) and mask.dtype == torch.bool
    assert (mask.sum(dim=1) == round(ratio * TOKENS)).all()
    assert torch.equal(masked[~mask], g_t[~mask])
    assert torch.equal(masked[mask], geo.mask_token.detach().expand(int(mask.sum()), GEO_DIM))
    again, mask_again = geo.mask_tokens(g_t, ratio, torch.Generator().manual_seed(0))
    assert torch.equal(mask, mask_again) and torch.equal(masked, again)


def test_mask_ratio_out_of_range():
    _, geo = _models()
    with pytest.raises(ValueError, match="ratio"):
        geo.mask_tokens(torch.randn(1, TOKENS, GEO_DIM), 1.5)
