"""VideoDiT: shapes, zero output at init, m_t, and overfitting a tiny batch."""

from __future__ import annotations

import torch

from gem4d_lite.flow.losses import flow_matching_loss
from gem4d_lite.flow.path import interpolate
from gem4d_lite.models.video_dit import VideoDiT


def _inputs(b=2, f=3, c=4, s=8, length=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(b, f, c, s, s, generator=g),
        torch.rand(b, generator=g),
        torch.randn(b, c, s, s, generator=g),
        torch.randint(0, 64, (b, length), generator=g),
    )


def test_shapes_and_zero_output_at_init():
    torch.manual_seed(0)
    model = VideoDiT(4, 8, 3, hidden=32, depth=3, heads=4, mid_block=2)
    velocity, m_t = model(*_inputs(), return_mid=True)
    assert velocity.shape == (2, 3, 4, 8, 8)
    assert m_t.shape == (2, 3 * 4 * 4, 32) and m_t.requires_grad
    assert torch.count_nonzero(velocity) == 0  # zero-initialized final layer
    assert model(*_inputs()).shape == velocity.shape


def test_default_model_size():
    model = VideoDiT(latent_channels=4, latent_size=8, num_frames=7)
    assert model.num_tokens == 112  # 16 tokens per frame (docs/design.md §9)
    assert 1.5e6 < sum(p.numel() for p in model.parameters()) < 2.5e6


def test_first_latent_and_instruction_reach_the_output():
    torch.manual_seed(0)
    model = VideoDiT(4, 8, 3, hidden=32, depth=2, heads=4, mid_block=1)
    with torch.no_grad():
        for p in model.parameters():
            if not p.any():
                p.normal_(0, 0.05)
    x_t, t, first, ids = _inputs()
    base = model(x_t, t, first, ids)
    assert not torch.allclose(base, model(x_t, t, first + 1, ids))
    assert not torch.allclose(base, model(x_t, t, first, (ids + 1) % 64))


def test_overfits_a_fixed_tiny_batch():
    torch.manual_seed(0)
    model = VideoDiT(4, 8, 3, hidden=64, depth=2, heads=4, mid_block=1)
    x_data, t, first, ids = _inputs(b=4, seed=1)
    noise = torch.randn(x_data.shape, generator=torch.Generator().manual_seed(2))
    x_t = interpolate(x_data, noise, t)
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = []
    for _ in range(100):
        loss = flow_matching_loss(model(x_t, t, first, ids), x_data, noise)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], (losses[0], losses[-1])


def _randomized(model: VideoDiT) -> VideoDiT:
    """The model with its zero-initialized weights drawn at random (so that every path carries signal)."""
    with torch.no_grad():
        for p in model.parameters():
            if not p.any():
                p.normal_(0, 0.05)
    return model


def test_instruction_tokens_reach_the_video_tokens_through_attention():
    """With the instruction MLP cut off (no word reaches adaLN), the words still change the output when they
    are tokens in the attention, and do not when they are not; m_t and the output keep the video tokens only."""
    x_t, t, first, ids = _inputs()
    for as_tokens in (False, True):
        torch.manual_seed(0)
        model = _randomized(VideoDiT(4, 8, 3, hidden=32, depth=2, heads=4, mid_block=1, instruction_tokens=as_tokens))
        with torch.no_grad():
            model.instruction_mlp[-1].weight.zero_()
            model.instruction_mlp[-1].bias.zero_()
        base, m_t = model(x_t, t, first, ids, return_mid=True)
        assert m_t.shape == (2, model.num_tokens, 32)
        assert torch.allclose(base, model(x_t, t, first, (ids + 1) % 64)) != as_tokens


def test_a_model_without_instruction_tokens_has_none_of_their_weights():
    off = VideoDiT(4, 8, 3, hidden=32, depth=2, heads=4)
    on = VideoDiT(4, 8, 3, hidden=32, depth=2, heads=4, instruction_tokens=True)
    extra = set(on.state_dict()) - set(off.state_dict())
    assert extra == {"word_tokens.weight", "word_tokens.bias", "word_positions"}
    assert set(off.state_dict()) <= set(on.state_dict())
