"""Paper Eq. 8 (train/analysis.py): grad_theta L = grad_theta L_vid + alpha (dL_geo/dm_t)(dm_t/dtheta).

On a tiny joint objective warmed up for a few steps (so the geometry DiT's zero-initialized output has moved):
the decomposition's two terms sum to the gradient of the training loss itself (JointObjective.forward), alpha
scales the geometry term and alpha = 0 zeroes it exactly, the geometry term reaches only the blocks up to m_t,
and a short run records the decomposition at the steps it says."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import Clips
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.train import analysis

torch.set_num_threads(1)
N, FRAMES, SIZE = 6, 3, 32  # 32 x 32 frames -> 8 x 8 latents -> 2 x 2 tokens per frame, 2 future frames
SMALL = {"hidden": 32, "depth": 3, "batch_size": 2}


@pytest.fixture(scope="module")
def clips(random_clips) -> Clips:
    return random_clips(N, FRAMES, SIZE)


@pytest.fixture(scope="module")
def vae(tiny_vae) -> TinyVAE:
    return tiny_vae(seed=0)


@pytest.fixture(scope="module")
def warmed(clips, vae):
    return analysis.warmed_objective(clips, vae, alpha=2.0, mid_block=1, steps=3, **SMALL)


def _flat(grads: dict[str, torch.Tensor], names) -> torch.Tensor:
    return torch.cat([grads[n].flatten() for n in names])


def test_the_two_terms_sum_to_the_gradient_of_the_training_loss(warmed):
    objective, batch = warmed
    names = [n for n, p in objective.video.named_parameters() if p.requires_grad]
    params = [p for n, p in objective.video.named_parameters() if p.requires_grad]
    loss, logs = objective(batch)  # the loss the trainer minimizes
    trained = torch.autograd.grad(loss, params, allow_unused=True)
    trained = torch.cat([(g if g is not None else torch.zeros_like(p)).flatten() for g, p in zip(trained, params)])
    grads = analysis.backbone_gradients(objective, batch)
    np.testing.assert_allclose(_flat(grads["joint"], names).numpy(), trained.numpy(), rtol=1e-5, atol=1e-9)
    row = analysis.gradient_decomposition(objective, batch)
    assert row["decomposition_error"] < 1e-5
    assert row["L_vid"] == pytest.approx(logs["L_vid"], rel=1e-6) and row["L_geo"] == pytest.approx(logs["L_geo"],
                                                                                                     rel=1e-6)
    appearance = _flat(grads["appearance"], names)
    geometry = _flat(grads["joint"], names) - appearance
    assert row["appearance_norm"] == pytest.approx(appearance.norm().item(), rel=1e-5)
    assert row["geometry_norm"] == pytest.approx(geometry.norm().item(), rel=1e-4) and row["geometry_norm"] > 0
    assert row["cosine"] == pytest.approx(torch.nn.functional.cosine_similarity(appearance, geometry, dim=0).item(),
                                          abs=1e-4)


def test_alpha_scales_the_geometry_term(warmed):
    objective, batch = warmed
    base = analysis.gradient_decomposition(objective, batch)
    config = objective.config
    objective.config = replace(config, alpha=2 * config.alpha)  # the same weights, twice the weight of L_geo
    try:
        doubled = analysis.gradient_decomposition(objective, batch)
    finally:
        objective.config = config
    assert doubled["geometry_norm"] == pytest.approx(2 * base["geometry_norm"], rel=1e-5)
    assert doubled["appearance_norm"] == pytest.approx(base["appearance_norm"], rel=1e-6)
    assert doubled["decomposition_error"] < 1e-5


def test_alpha_zero_gives_an_exactly_zero_geometry_term(clips, vae):
    objective, batch = analysis.warmed_objective(clips, vae, alpha=0.0, steps=3, **SMALL)
    row = analysis.gradient_decomposition(objective, batch)
    assert row["geometry_norm"] == 0.0 and row["decomposition_error"] < 1e-6
    grads = analysis.backbone_gradients(objective, batch)
    assert all(torch.equal(grads["joint"][n], grads["appearance"][n]) for n in grads["joint"])


def test_the_geometry_term_reaches_only_the_blocks_up_to_m_t(warmed):
    objective, batch = warmed  # m_t = the output of block 1 of 3
    grads = analysis.backbone_gradients(objective, batch)
    geometry = {n: grads["joint"][n] - grads["appearance"][n] for n in grads["joint"]}
    blocks = analysis.block_norms(geometry, objective.config.depth)
    assert blocks[0] > 0 and np.all(blocks[1:] == 0)
    assert all(float(g.norm()) == 0.0 for n, g in geometry.items() if n.startswith("final_layer"))
    assert np.all(analysis.block_norms(grads["appearance"], objective.config.depth) > 0)


def test_a_short_run_records_the_decomposition_where_it_says(clips, vae):
    rows = analysis.short_run(clips, vae, steps=7, every=3, **SMALL)
    assert [r["step"] for r in rows] == [0, 3, 6]
    assert rows[0]["geometry_norm"] == 0.0  # the geometry DiT's output layer starts at zero (adaLN-Zero)
    assert all(r["geometry_norm"] > 0 for r in rows[1:])
    assert max(r["decomposition_error"] for r in rows) < 1e-4
    again = analysis.short_run(clips, vae, steps=7, every=3, **SMALL)
    assert rows == again  # seeded: the same run


def test_the_hand_made_gradient_through_m_t_is_joint_minus_appearance(clips, vae):
    """Eq. 8's second term by autograd through m_t, (dL_geo/dm_t)(dm_t/dtheta), times alpha."""
    objective, batch = analysis.warmed_objective(clips, vae, alpha=2.0, mid_block=1, steps=3, **SMALL)
    named = [(n, p) for n, p in objective.video.named_parameters() if p.requires_grad]
    _, m_t = objective.video_loss(batch)
    l_geo = objective.geometry_loss(batch, m_t)
    d_m = torch.autograd.grad(l_geo, m_t, retain_graph=True)[0]
    through = torch.autograd.grad(m_t, [p for _, p in named], grad_outputs=d_m, allow_unused=True)
    mine = {n: 2.0 * (g if g is not None else torch.zeros_like(p)) for (n, p), g in zip(named, through)}
    ref = analysis.backbone_gradients(objective, batch)
    diff = torch.cat([(ref["joint"][n] - ref["appearance"][n]).flatten() for n, _ in named])
    flat = torch.cat([mine[n].flatten() for n, _ in named])
    assert diff.norm() > 0
    assert ((flat - diff).norm() / diff.norm()).item() < 1e-4


def test_decomposition_rows_check_their_arguments_and_are_described(clips, vae):
    with pytest.raises(ValueError, match="mid_block"):
        analysis.decomposition_rows(clips, vae, mid_block=4, steps=2, **SMALL)
    with pytest.raises(ValueError, match="steps"):
        analysis.decomposition_rows(clips, vae, steps=0, **SMALL)
    rows = analysis.decomposition_rows(clips, vae, alpha=0.0, steps=4, every=1, **SMALL)
    assert [r["geometry_norm"] for r in rows] == [0.0] * 4
    assert "at most" in analysis.describe_rows(rows)
    with pytest.raises(ValueError, match="rows"):
        analysis.check_rows([])
