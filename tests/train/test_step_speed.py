"""The faster training step computes the same thing as the plain one (issue: speed of the step).

The fused kernels (``torch.addcmul`` in the adaLN modulation and the gated residuals, fused AdamW)
must give the textbook formulas' loss, gradients and update up to float rounding.
"""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.models import dit
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.trainer import LoopConfig, make_optimizer
from gem4d_lite.train.world_model_job import JointObjective

torch.set_num_threads(1)


def _textbook_block(self: dit.DiTBlock, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """DiT's block as facebookresearch/DiT writes it: separate multiplies and adds."""
    shift_msa, scale_msa, gate_msa, shift_mlp, scale_mlp, gate_mlp = self.adaLN_modulation(c).chunk(6, dim=-1)
    h = self.norm1(x) * (1 + scale_msa.unsqueeze(1)) + shift_msa.unsqueeze(1)
    x = x + gate_msa.unsqueeze(1) * self.attn(h)
    h = self.norm2(x) * (1 + scale_mlp.unsqueeze(1)) + shift_mlp.unsqueeze(1)
    return x + gate_mlp.unsqueeze(1) * self.mlp(h)


def _textbook_final(self: dit.FinalLayer, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    shift, scale = self.adaLN_modulation(c).chunk(2, dim=-1)
    return self.linear(self.norm(x) * (1 + scale.unsqueeze(1)) + shift.unsqueeze(1))


def _batch(objective: JointObjective, geo_dim: int) -> dict:
    from gem4d_lite.train.world_model_job import random_batch

    return random_batch(objective.config, 4, geo_dim, torch.Generator().manual_seed(3))


def _loss_and_grads(objective: JointObjective, batch: dict) -> tuple[float, dict[str, torch.Tensor]]:
    objective.zero_grad(set_to_none=True)
    loss, _ = objective(batch)
    loss.backward()
    return loss.item(), {n: p.grad.clone() for n, p in objective.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("variant, geo_dim", [("none", 0), ("dynamic", 32)])
def test_one_step_loss_and_gradients_equal_the_textbook_block(monkeypatch, variant, geo_dim):
    torch.manual_seed(0)
    config = WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), instruction_length=MAX_WORDS,
                              hidden=64, depth=3, geo_hidden=32, geo_depth=1)
    objective = JointObjective(config, geo_dim=geo_dim)
    with torch.no_grad():  # leave adaLN-Zero's zero init, so that the gates and shifts matter
        for p in objective.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    batch = _batch(objective, max(geo_dim, 1))
    fast_loss, fast = _loss_and_grads(objective, batch)
    monkeypatch.setattr(dit.DiTBlock, "forward", _textbook_block)
    monkeypatch.setattr(dit.FinalLayer, "forward", _textbook_final)
    plain_loss, plain = _loss_and_grads(objective, batch)
    assert fast_loss == pytest.approx(plain_loss, rel=1e-6)
    assert fast.keys() == plain.keys() and len(fast) > 10
    for name in fast:
        torch.testing.assert_close(fast[name], plain[name], rtol=1e-4, atol=1e-6, msg=name)


def test_fused_adamw_makes_the_for_loop_update():
    torch.manual_seed(0)
    params = [torch.nn.Parameter(torch.randn(7, 5)), torch.nn.Parameter(torch.randn(5))]
    twins = [torch.nn.Parameter(p.detach().clone()) for p in params]
    start = params[0].detach().clone()
    loop = LoopConfig(lr=1e-2, weight_decay=0.01)
    fused = make_optimizer(params, loop)
    plain = torch.optim.AdamW(twins, lr=loop.lr, weight_decay=loop.weight_decay, foreach=False)
    assert fused.defaults["fused"]
    for step in range(5):
        grads = [torch.randn_like(p) for p in params]
        for group, optimizer in ((params, fused), (twins, plain)):
            for p, g in zip(group, grads):
                p.grad = g.clone()
            optimizer.step()
    for a, b in zip(params, twins):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
    assert (params[0] - start).abs().max() > 1e-3  # five steps of lr 1e-2 moved it
