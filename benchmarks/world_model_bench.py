"""World-model speed, measured side by side in one run (issue 3's benchmark).

Prints, with the machine's cores and torch's thread count:

- the training step time of ``dynamic`` (joint objective, geometry DiT attached) divided by
  that of ``none`` (video only), same batch, same model size (goal <= 1.25);
- the sampling time of a rollout from the joint model with its geometry branch attached divided
  by the same model with the branch removed (goal 1.00: the sampler never calls the branch),
  and whether the two rollouts are bit-identical;
- the achieved training FLOP/s of the video DiT (forward + backward FLOPs counted by
  torch.utils.flop_counter) divided by fp32 ``torch.mm`` FLOP/s measured in the same run
  (goal >= 0.5).

    python benchmarks/world_model_bench.py [--steps 20] [--batch 16]
"""

from __future__ import annotations

import argparse
import os
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.world_model import rollout, rollout_noise
from gem4d_lite.train.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.train.world_model_job import JointObjective, WorldModelConfig


def random_batch(config: WorldModelConfig, batch: int, geo_dim: int, generator: torch.Generator) -> dict:
    """A batch with the shapes of WorldModelJob.batch (random values; speed does not depend on them)."""
    video = config.build_video()
    tokens = video.num_tokens
    shape = (batch, config.num_frames, config.latent_channels, config.latent_size, config.latent_size)
    return {"latents": torch.randn(shape, generator=generator), "noise": torch.randn(shape, generator=generator),
            "first": torch.randn(shape[:1] + shape[2:], generator=generator),
            "ids": torch.randint(1, len(config.vocabulary), (batch, MAX_WORDS), generator=generator),
            "t": torch.rand(batch, generator=generator),
            "g0": torch.randn(batch, tokens, geo_dim, generator=generator),
            "g_noise": torch.randn(batch, tokens, geo_dim, generator=generator),
            "mask_scores": torch.rand(batch, tokens, generator=generator)}


def step_seconds(objective: JointObjective, batch: dict, steps: int) -> float:
    """Median wall time of a full optimizer step (forward, backward, AdamW)."""
    optimizer = torch.optim.AdamW(objective.parameters(), lr=1e-4)
    times = []
    for _ in range(steps + 2):
        start = time.perf_counter()
        loss, _ = objective(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        times.append(time.perf_counter() - start)
    return sorted(times[2:])[len(times[2:]) // 2]


def mm_flops_per_second(size: int = 512, repeats: int = 20) -> float:
    """fp32 torch.mm FLOP/s on size x size matrices (2 n^3 FLOPs per product)."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    for _ in range(3):
        a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        torch.mm(a, b)
    return 2 * size**3 * repeats / (time.perf_counter() - start)


def video_training_flops(objective: JointObjective, batch: dict) -> float:
    """FLOPs of one forward + backward of the video loss (counted, not estimated)."""
    with FlopCounterMode(display=False) as counter:
        loss, _ = objective.video_loss(batch)
        loss.backward()
    return float(counter.get_total_flops())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--batch", type=int, default=16)
    args = parser.parse_args()
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    base = dict(vocabulary=world_vocabulary(), instruction_length=MAX_WORDS)
    none = JointObjective(WorldModelConfig(variant="none", **base))
    dynamic = JointObjective(WorldModelConfig(variant="dynamic", **base), geo_dim=128)
    dynamic.video.load_state_dict(none.video.state_dict())
    batch = random_batch(none.config, args.batch, 128, generator)

    t_none = step_seconds(none, batch, args.steps)
    t_dynamic = step_seconds(dynamic, batch, args.steps)
    flops = video_training_flops(none, batch)
    mm = mm_flops_per_second()

    vae = TinyVAE().eval()
    first = torch.rand(8, 3, 64, 64) * 2 - 1
    ids = batch["ids"][:8]
    noise = rollout_noise(list(range(8)), dynamic.video)
    geometry = dynamic.geometry

    def timed() -> tuple[float, torch.Tensor]:
        start = time.perf_counter()
        frames = rollout(dynamic.video, vae, first, ids, noise, steps=10)
        return time.perf_counter() - start, frames

    timed()  # warm-up
    with_times, without_times = [], []
    for _ in range(3):  # interleaved: the same model with its geometry branch attached, then removed
        dynamic.geometry = geometry
        t, frames_with = timed()
        with_times.append(t)
        dynamic.geometry = None
        t, frames_without = timed()
        without_times.append(t)
    dynamic.geometry = geometry
    t_with, t_without = sorted(with_times)[1], sorted(without_times)[1]

    print(f"machine: {os.cpu_count()} cores, torch threads {torch.get_num_threads()}, torch {torch.__version__}")
    print(f"video DiT: {sum(p.numel() for p in none.video.parameters()) / 1e6:.2f} M params, "
          f"geometry DiT: {sum(p.numel() for p in dynamic.geometry.parameters()) / 1e6:.2f} M params, "
          f"batch {args.batch}")
    print(f"training step: none {t_none * 1e3:.0f} ms, dynamic {t_dynamic * 1e3:.0f} ms -> "
          f"ratio dynamic/none = {t_dynamic / t_none:.2f} (goal <= 1.25)")
    print(f"sampling (8 clips, 10 Heun steps, median of 3): with geometry branch {t_with:.3f} s, without "
          f"{t_without:.3f} s -> ratio = {t_with / t_without:.2f} (goal 1.00); bit-identical: "
          f"{torch.equal(frames_with, frames_without)}")
    achieved = flops / t_none
    print(f"video DiT training: {flops / 1e9:.2f} GFLOP per step -> {achieved / 1e9:.1f} GFLOP/s; fp32 torch.mm "
          f"(512^3): {mm / 1e9:.1f} GFLOP/s -> ratio = {achieved / mm:.2f} (goal >= 0.5)")


if __name__ == "__main__":
    main()
