"""Where a training step's time goes: ``torch.profiler`` self-CPU time of the video DiT's step, by kind of op."""

from __future__ import annotations

from collections import defaultdict

import torch
from torch.profiler import ProfilerActivity, profile

from gem4d_lite.bench.world_model import shipped_settings
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.trainer import LoopConfig, make_optimizer
from gem4d_lite.train.world_model_job import TEACHER_DIM, JointObjective, random_batch

# aten op names (forward and autograd backward nodes) -> kind: a fragment in the name, first match wins
KINDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("attention", ("attention", "flash", "sdpa")),
    ("matmul", ("::mm", "mmbackward", "addmm", "bmm", "matmul", "linear", "conv")),
    ("optimizer", ("adam", "optimizer")),
    ("normalization", ("layer_norm", "group_norm")),
    ("GELU / SiLU", ("gelu", "silu", "tanh")),
)
LAYOUT_OPS = {"copy_", "clone", "contiguous", "cat", "stack", "permute", "transpose", "view", "reshape", "expand",
              "slice", "select", "index", "index_select", "unbind", "split", "chunk", "t", "empty", "empty_like",
              "zero_", "zeros", "fill_", "as_strided", "_to_copy", "to", "unsqueeze", "squeeze", "flatten",
              "unflatten", "narrow", "repeat", "roll", "_unsafe_view", "new_zeros", "resize_"}
LAYOUT, OTHER = "copies and layout", "other elementwise and reductions"


def kind_of(op_name: str) -> str:
    """The kind an aten op (``aten::mm``) or autograd node (``MmBackward0``) counts under."""
    name = op_name.lower()
    for kind, fragments in KINDS:
        if any(f in name for f in fragments):
            return kind
    bare = name.removeprefix("aten::")
    return LAYOUT if bare in LAYOUT_OPS or bare.rstrip("0123456789").removesuffix("backward") in LAYOUT_OPS else OTHER


def step_profile(steps: int = 3, batch: int = 16, **size) -> dict[str, float]:
    """Share of the self-CPU time of ``steps`` full training steps (forward, backward, AdamW) of the `none`
    video DiT per kind of op, after one warm-up step. ``size``: WorldModelConfig fields (hidden, patch, ...)."""
    torch.manual_seed(0)
    config = WorldModelConfig(variant="none", **{**shipped_settings(), **size})
    objective = JointObjective(config)
    data = random_batch(config, batch, TEACHER_DIM, torch.Generator().manual_seed(0))
    optimizer = make_optimizer(list(objective.parameters()), LoopConfig(lr=1e-4))

    def step():
        loss, _ = objective(data)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    totals: dict[str, float] = defaultdict(float)
    for event in prof.key_averages():
        if event.key.startswith(("aten::", "Optimizer")) or "Backward" in event.key:
            totals[kind_of(event.key)] += event.self_cpu_time_total
    whole = sum(totals.values())
    kinds = [kind for kind, _ in KINDS] + [LAYOUT, OTHER]
    return {kind: totals[kind] / whole for kind in kinds if totals[kind] > 0}


if __name__ == "__main__":
    for name, size in {"shipped": {}, "2x width": {"hidden": 320}, "8x8-pixel tokens": {"patch": 2}}.items():
        shares = step_profile(**size)
        print(name + ": " + ", ".join(f"{kind} {share:.0%}" for kind, share in shares.items()))
