"""The step profile sorts every op into a kind and its shares cover the whole step."""

from __future__ import annotations

import pytest
import torch

from gem4d_lite.bench.step_profile import LAYOUT, OTHER, kind_of, step_profile

torch.set_num_threads(1)


@pytest.mark.parametrize("op, kind", [
    ("aten::mm", "matmul"), ("MmBackward0", "matmul"), ("aten::addmm", "matmul"),
    ("aten::_scaled_dot_product_flash_attention_for_cpu", "attention"),
    ("aten::native_layer_norm_backward", "normalization"), ("aten::gelu", "GELU / SiLU"),
    ("aten::copy_", LAYOUT), ("aten::t", LAYOUT), ("aten::sqrt", OTHER), ("aten::mul", OTHER),
    ("Optimizer.step#AdamW.step", "optimizer"),
])
def test_ops_fall_under_their_kind(op, kind):
    assert kind_of(op) == kind


def test_shares_cover_the_step_and_matmuls_lead():
    shares = step_profile(steps=1, batch=2)
    assert sum(shares.values()) == pytest.approx(1.0)
    assert max(shares, key=shares.get) == "matmul"
    assert {"matmul", "attention", "normalization"} <= set(shares)
