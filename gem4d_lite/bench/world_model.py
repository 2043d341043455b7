"""World-model speed: training step, FLOP/s against ``torch.mm``, sampling with / without the branch."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass

import torch
from torch.utils.flop_counter import FlopCounterMode

from gem4d_lite.bench.host import has_native_bf16
from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.world_model import rollout, rollout_noise
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.studies.recipes import WORLD_SETTINGS
from gem4d_lite.train.trainer import LoopConfig, make_optimizer
from gem4d_lite.train.world_model_job import TEACHER_DIM, JointObjective, random_batch



def step_seconds(objective: JointObjective, batch: dict, steps: int, bf16: bool = False) -> float:
    """Median wall time (s) of a full optimizer step (forward, backward, the trainer's AdamW) after 2 warm-up steps;
    ``bf16``: the forward pass under CPU bfloat16 autocast (fp32 weights and optimizer)."""
    optimizer = make_optimizer(list(objective.parameters()), LoopConfig(lr=1e-4))
    times = []
    for _ in range(steps + 2):
        start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss, _ = objective(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        times.append(time.perf_counter() - start)
    times = sorted(times[2:])
    return times[len(times) // 2]


def mm_flops_per_second(size: int = 512, repeats: int = 20) -> float:
    """fp32 ``torch.mm`` FLOP/s on size x size matrices (2 n^3 FLOPs per product)."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    for _ in range(3):
        a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        torch.mm(a, b)
    return 2 * size**3 * repeats / (time.perf_counter() - start)


def video_training_flops(objective: JointObjective, batch: dict) -> float:
    """FLOPs of one forward + backward of the video loss (counted by torch.utils.flop_counter)."""
    with FlopCounterMode(display=False) as counter:
        loss, _ = objective.video_loss(batch)
        loss.backward()
    return float(counter.get_total_flops())


@dataclass
class WorldModelSpeed:
    """Seconds per training step (none / dynamic / none with 8 x 8-pixel tokens), FLOPs per step,
    fp32 mm FLOP/s, and sampling seconds of the same joint model with its geometry branch attached /
    removed."""

    step_none_s: float
    step_dynamic_s: float
    step_fine_tokens_s: float
    fine_tokens_per_frame: int
    video_flops_per_step: float
    mm_flops_per_s: float
    sample_with_branch_s: float
    sample_without_branch_s: float
    bit_identical: bool
    video_params: int
    geometry_params: int
    batch: int
    sample_clips: int
    sample_steps: int


def shipped_settings() -> dict:
    """The WorldModelConfig fields of the shipped world models but the variant: the tokenizer's, and the recipe's
    settings (``recipes.WORLD_SETTINGS``, e.g. the instruction tokens), so that every row times the shipped step."""
    return dict(vocabulary=world_vocabulary(), instruction_length=MAX_WORDS, **WORLD_SETTINGS)


def measure_world_model(steps: int = 20, batch: int = 16, sample_clips: int = 8, sample_steps: int = 10,
                        repeats: int = 6) -> WorldModelSpeed:
    """Measure the shipped world-model architecture (random weights: speed does not depend on them),
    and, for the lever the README's roadmap names, the same `none` model with latent patch 2 (8 x 8-pixel
    tokens, 4x as many), timed for a quarter of ``steps`` (at least 1)."""
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    base = shipped_settings()
    none = JointObjective(WorldModelConfig(variant="none", **base))
    dynamic = JointObjective(WorldModelConfig(variant="dynamic", **base), geo_dim=TEACHER_DIM)
    dynamic.video.load_state_dict(none.video.state_dict())
    data = random_batch(none.config, batch, TEACHER_DIM, generator)
    t_none = step_seconds(none, data, steps)
    t_dynamic = step_seconds(dynamic, data, steps)
    fine = JointObjective(WorldModelConfig(variant="none", patch=none.config.patch // 2, **base))
    t_fine = step_seconds(fine, random_batch(fine.config, batch, TEACHER_DIM, generator), max(1, steps // 4))
    flops = video_training_flops(none, data)
    mm = mm_flops_per_second()

    vae = TinyVAE().eval()
    first = torch.rand(sample_clips, 3, 64, 64) * 2 - 1
    ids = torch.randint(1, len(none.config.vocabulary), (sample_clips, MAX_WORDS), generator=generator)
    noise = rollout_noise(list(range(sample_clips)), dynamic.video)
    geometry = dynamic.geometry

    def timed() -> tuple[float, torch.Tensor]:
        start = time.perf_counter()
        frames = rollout(dynamic.video, vae, first, ids, noise, steps=sample_steps)
        return time.perf_counter() - start, frames

    timed()  # warm-up
    times: dict[bool, list[float]] = {True: [], False: []}
    frames: dict[bool, torch.Tensor] = {}
    identical = True
    for i in range(repeats):  # the same model with its branch attached / removed, in ABBA order so
        for attached in ((True, False) if i % 2 == 0 else (False, True)):  # neither always runs first
            dynamic.geometry = geometry if attached else None
            t, frames[attached] = timed()
            times[attached].append(t)
        identical &= torch.equal(frames[True], frames[False])
    dynamic.geometry = geometry
    with_times, without_times = times[True], times[False]
    return WorldModelSpeed(
        step_none_s=t_none, step_dynamic_s=t_dynamic, step_fine_tokens_s=t_fine,
        fine_tokens_per_frame=fine.video.num_tokens // fine.config.num_frames, video_flops_per_step=flops,
        mm_flops_per_s=mm,
        sample_with_branch_s=sorted(with_times)[repeats // 2], sample_without_branch_s=sorted(without_times)[repeats // 2],
        bit_identical=bool(identical), video_params=sum(p.numel() for p in none.video.parameters()),
        geometry_params=sum(p.numel() for p in geometry.parameters()), batch=batch, sample_clips=sample_clips,
        sample_steps=sample_steps)


@dataclass
class SizeSpeed:
    """Training FLOP/s of the video DiT at one size, and the step time it came from."""

    name: str
    step_s: float
    flops_per_step: float
    bf16_step_s: float | None = None  # the same step under bfloat16 autocast, where the CPU has native bf16

    @property
    def flops_per_s(self) -> float:
        return self.flops_per_step / self.step_s


def measure_sizes(steps: int = 6, batch: int = 16) -> list[SizeSpeed]:
    """The `none` video step at the shipped size, at twice the width and with 8 x 8-pixel tokens
    (patch 2: 4x the tokens), the sizes the world models are likely to need."""
    base = dict(variant="none", **shipped_settings())
    shipped = WorldModelConfig(**base)
    sizes = {"shipped": {}, "2x width": {"hidden": 2 * shipped.hidden},
             "8x8-pixel tokens": {"patch": shipped.patch // 2}}
    generator = torch.Generator().manual_seed(0)
    out = []
    for name, change in sizes.items():
        torch.manual_seed(0)
        objective = JointObjective(WorldModelConfig(**base, **change))
        data = random_batch(objective.config, batch, TEACHER_DIM, generator)
        bf16 = step_seconds(objective, data, steps, bf16=True) if has_native_bf16() else None
        out.append(SizeSpeed(name, step_seconds(objective, data, steps), video_training_flops(objective, data), bf16))
    return out


def compile_speed(steps: int = 10, batch: int = 16) -> tuple[float, float, float]:
    """(eager step s, ``torch.compile``d step s, seconds of the first compiled step) of the shipped `none`
    video step, to weigh the compile time against its gain over a run's length."""
    torch.manual_seed(0)
    base = dict(variant="none", **shipped_settings())
    objective = JointObjective(WorldModelConfig(**base))
    data = random_batch(objective.config, batch, TEACHER_DIM, torch.Generator().manual_seed(0))
    eager = step_seconds(objective, data, steps)
    compiled = JointObjective(WorldModelConfig(**base))
    compiled.video.compile()
    start = time.perf_counter()
    loss, _ = compiled(data)
    loss.backward()
    first = time.perf_counter() - start
    return eager, step_seconds(compiled, data, steps), first


_STEP_IN_A_FRESH_PROCESS = """
import sys, torch
from gem4d_lite.bench.world_model import shipped_settings, step_seconds
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.world_model_job import TEACHER_DIM, JointObjective, random_batch
torch.manual_seed(0)
objective = JointObjective(WorldModelConfig(variant="none", **shipped_settings()))
data = random_batch(objective.config, 16, TEACHER_DIM, torch.Generator().manual_seed(0))
print(step_seconds(objective, data, int(sys.argv[1])))
"""


def wait_policy_speed(steps: int = 6, rounds: int = 2) -> dict[str, float]:
    """Median step (s) of the shipped `none` model in fresh processes under each OpenMP wait policy
    (``OMP_WAIT_POLICY`` is read once, when torch starts): the default (threads spin on after a parallel
    region) against PASSIVE (they sleep). Rounds alternate the order."""
    policies = {"default": None, "PASSIVE": "PASSIVE"}
    times: dict[str, list[float]] = {name: [] for name in policies}
    for i in range(rounds):
        for name in (list(policies) if i % 2 == 0 else list(policies)[::-1]):
            env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
            if policies[name]:
                env["OMP_WAIT_POLICY"] = policies[name]
            out = subprocess.run([sys.executable, "-c", _STEP_IN_A_FRESH_PROCESS, str(steps)], env=env,
                                 capture_output=True, text=True, check=True)
            times[name].append(float(out.stdout.split()[-1]))
    return {name: statistics.median(t) for name, t in times.items()}
