"""One training loop for every model of gem4d_lite (VAE, teachers, depth estimator, world model).

A :class:`TrainJob` says WHAT is trained: a module whose ``forward(batch)`` returns
``(loss, logs)``, how to draw a batch from a ``torch.Generator``, and which tensors and
config make up the shipped checkpoint. :func:`train` says HOW: AdamW with linear warm-up
and cosine decay, gradient clipping, an optional EMA of the weights, a tqdm progress bar,
logging every ``log_every`` steps to ``log.csv``, ``log.json`` and a rerun recording
``train.rrd``, checkpoints (safetensors + JSON, atomic and sealed) with the optimizer and RNG
state for an exact resume, and intermediate snapshots for learning curves.

Resume is the default: a resume state is written every ``resume_every`` steps, at every
snapshot and at the end, and a run started again in the same folder continues from it with
the same schedule, so a killed run loses at most ``resume_every`` steps. The state records
the sha256 of what the run depends on (``depends_on``: the VAE, a teacher, the training
data) and refuses, in one line, to resume when one of them changed; the log keeps no row
past the step it resumes from, so no row appears twice.

Distributed: launched with ``torchrun --nproc_per_node=N``, the same call initializes a
process group (gloo on CPU, nccl on CUDA), wraps the module in DistributedDataParallel,
gives each rank its own batch stream (seed + 1000 * rank), logs losses averaged over ranks and
lets rank 0 alone write files. ``batch_size`` is per rank.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import rerun as rr
import torch
import torch.distributed as dist
from torch import nn
from tqdm.auto import tqdm

from gem4d_lite.checkpoints.io import CheckpointError, load_state, read_header, read_tensors, save_checkpoint


@dataclass
class LoopConfig:
    """How to train (what to train is the job's business).

    steps: optimizer steps; batch_size: samples per step and rank; lr: peak learning rate;
    warmup_steps: linear warm-up; min_lr_ratio: cosine decay ends at lr * min_lr_ratio;
    weight_decay: AdamW decay; grad_clip: max global grad norm (0 = off); ema_decay: EMA of
    the weights shipped instead of the raw ones (0 = off); seed: batch stream seed;
    log_every: steps between log rows; snapshot_every: steps between intermediate snapshots
    (0 = none); resume_every: steps between resume states (0 = only at snapshots and the end);
    device: torch device string; progress: show a tqdm bar.
    """

    steps: int = 1000
    batch_size: int = 16
    lr: float = 3e-4
    warmup_steps: int = 50
    min_lr_ratio: float = 0.1
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    ema_decay: float = 0.0
    seed: int = 0
    log_every: int = 25
    snapshot_every: int = 0
    resume_every: int = 200
    device: str = "cpu"
    progress: bool = True

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 1:
            raise ValueError(f"steps and batch_size must be >= 1, got {self.steps}, {self.batch_size}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must lie in [0, 1), got {self.ema_decay}")
        if self.log_every < 1:
            raise ValueError(f"log_every must be >= 1, got {self.log_every}")
        if min(self.grad_clip, self.warmup_steps, self.snapshot_every, self.resume_every) < 0:
            raise ValueError(f"grad_clip, warmup_steps, snapshot_every and resume_every must be >= 0 (0 = off), got "
                             f"{self.grad_clip}, {self.warmup_steps}, {self.snapshot_every}, {self.resume_every}")


# LoopConfig fields that change where files go or what is shown, not what is computed
INCIDENTAL_LOOP_FIELDS = ("steps", "progress", "snapshot_every", "resume_every", "log_every")


class TrainJob(Protocol):
    """What :func:`train` needs from a model (see the module docstring)."""

    kind: str
    module: nn.Module

    def batch(self, generator: torch.Generator, batch_size: int, device: torch.device) -> Any: ...

    def config(self) -> dict: ...

    def export(self, module: nn.Module) -> dict[str, torch.Tensor]: ...


@dataclass
class TrainResult:
    """Where the final checkpoint is, how long it took, and the last log row."""

    checkpoint: Path
    seconds: float
    steps: int
    last_log: dict


def learning_rate(step: int, loop: LoopConfig) -> float:
    """Linear warm-up to ``lr`` over ``warmup_steps``, then cosine decay to ``lr * min_lr_ratio``."""
    if step < loop.warmup_steps:
        return loop.lr * (step + 1) / loop.warmup_steps
    progress = (step - loop.warmup_steps) / max(1, loop.steps - loop.warmup_steps)
    cosine = 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))
    return loop.lr * (loop.min_lr_ratio + (1 - loop.min_lr_ratio) * cosine)


def make_optimizer(params: list[nn.Parameter], loop: LoopConfig) -> torch.optim.AdamW:
    """AdamW with ``fused=True`` (one multi-tensor kernel per step instead of a Python loop over the
    parameters; the same update up to float rounding, tests/train/test_step_speed.py)."""
    return torch.optim.AdamW(params, lr=loop.lr, weight_decay=loop.weight_decay, fused=True)


def _distributed(device: torch.device) -> tuple[int, int]:
    """(rank, world size), initializing the process group under torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return (dist.get_rank(), dist.get_world_size()) if dist.is_initialized() else (0, 1)


def _optimizer_tensors(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], list]:
    state = optimizer.state_dict()
    tensors = {f"optim/{index}/{key}": value for index, slots in state["state"].items()
               for key, value in slots.items() if isinstance(value, torch.Tensor)}
    return tensors, state["param_groups"]


def _restore_optimizer(optimizer: torch.optim.Optimizer, tensors: dict, groups: list) -> None:
    state: dict[int, dict] = {}
    for name, value in tensors.items():
        if name.startswith("optim/"):
            _, index, key = name.split("/", 2)
            state.setdefault(int(index), {})[key] = value
    optimizer.load_state_dict({"state": state, "param_groups": groups})


class _Logger:
    """log.csv + log.json + train.rrd (rank 0 only)."""

    def __init__(self, out: Path, kind: str, resumed_from: int) -> None:
        append = resumed_from > 0
        self.json_path = out / "log.json"
        rows = json.loads(self.json_path.read_text()) if append and self.json_path.exists() else []
        # rows logged after the resume state was written are logged again by the resumed run
        self.rows: list[dict] = [row for row in rows if row["step"] <= resumed_from]
        self.csv_path = out / "log.csv"
        self.recording = rr.RecordingStream(f"gem4d_lite_train_{kind}")
        self.recording.save(out / ("train_resumed.rrd" if append else "train.rrd"))
        self._rr = rr

    def log(self, row: dict) -> None:
        self.rows.append(row)
        self.recording.set_time("step", sequence=int(row["step"]))
        for key, value in row.items():
            if key != "step":
                self.recording.log(f"train/{key}", self._rr.Scalars(float(value)))
        keys = sorted({k for r in self.rows for k in r}, key=lambda k: (k != "step", k))
        with open(self.csv_path, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=keys)
            writer.writeheader()
            writer.writerows(self.rows)
        tmp = self.json_path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.rows))
        os.replace(tmp, self.json_path)

    def close(self) -> None:
        self.recording.flush()
        self.recording.disconnect()


def train(job: TrainJob, loop: LoopConfig, out: str | Path, resume: bool = True,
          name: str = "model", depends_on: dict[str, str] | None = None) -> TrainResult:
    """Train ``job.module`` in place and write ``out/<name>.{safetensors,json}``.

    With ``resume=True`` (the default) and ``out/resume.*`` present, continues from that state
    (weights, EMA, optimizer, step, batch stream) so that the result equals an uninterrupted
    run; ``resume=False`` starts afresh and overwrites it. ``depends_on``: name -> sha256 of
    each input the run depends on (see :func:`file_sha256`), recorded in the resume state and
    checked before resuming.
    """
    run = _Run.start(job, loop, Path(out), resume, dict(depends_on or {}))
    logger = _Logger(run.out, job.kind, resumed_from=run.start_step) if run.is_main else None
    t0 = time.perf_counter()
    bar = tqdm(range(run.start_step, loop.steps), initial=run.start_step, total=loop.steps, desc=f"train {job.kind}",
               disable=not (loop.progress and run.is_main), mininterval=2.0)
    sums: dict[str, float] = {}
    count = 0
    last_row: dict = {}
    run.module.train()
    for step in bar:
        for key, value in run.step(step).items():
            sums[key] = sums.get(key, 0.0) + value
        count += 1
        done = step + 1
        if done % loop.log_every == 0 or done == loop.steps:
            means = run.mean_over_ranks({k: v / count for k, v in sums.items()})
            if run.is_main:
                seconds = run.elapsed_before + time.perf_counter() - t0
                last_row = {"step": done, "seconds": round(seconds, 3), "lr": learning_rate(step, loop), **means}
                logger.log(last_row)
                bar.set_postfix(loss=f"{last_row['loss']:.4f}")
            sums, count = {}, 0
        run.keep(done, lambda: run.elapsed_before + time.perf_counter() - t0)
    bar.close()
    return run.finish(name, run.elapsed_before + time.perf_counter() - t0, last_row, logger)


@dataclass
class _Run:
    """One training run's state: the module (and its DDP wrapper), optimizer, EMA, batch stream and ranks."""

    job: TrainJob
    loop: LoopConfig
    out: Path
    depends_on: dict[str, str]
    device: torch.device
    rank: int
    world: int
    module: nn.Module
    model: nn.Module  # the module, or its DistributedDataParallel wrapper
    trainable: list[nn.Parameter]
    optimizer: torch.optim.Optimizer
    ema: list[torch.Tensor] | None
    generator: torch.Generator
    start_step: int = 0
    elapsed_before: float = 0.0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def resume_stem(self) -> Path:
        return self.out / "resume"

    @classmethod
    def start(cls, job: TrainJob, loop: LoopConfig, out: Path, resume: bool, depends_on: dict[str, str]) -> "_Run":
        """A fresh run, or the one saved in ``out/resume.*`` (with ``resume``); ranks and DDP set up, ``out`` made."""
        device = torch.device(loop.device)
        rank, world = _distributed(device)
        module = job.module.to(device)
        trainable = [p for p in module.parameters() if p.requires_grad]
        optimizer = make_optimizer(trainable, loop)
        ema = [p.detach().clone() for p in module.parameters()] if loop.ema_decay else None
        generator = torch.Generator().manual_seed(loop.seed + 1000 * rank)
        run = cls(job, loop, out, depends_on, device, rank, world, module, module, trainable, optimizer, ema, generator)
        if resume and run.resume_stem.with_suffix(".json").exists():
            run.start_step, run.elapsed_before = _restore(run.resume_stem, job, loop, module, optimizer, ema, generator,
                                                          rank, depends_on)
        if world > 1:
            run.model = nn.parallel.DistributedDataParallel(module, find_unused_parameters=True)
        if run.is_main:
            out.mkdir(parents=True, exist_ok=True)
        return run

    def step(self, step: int) -> dict[str, float]:
        """One optimizer step (learning rate, batch, loss, clipped gradients, EMA); the loss, grad norm and logs."""
        loop = self.loop
        for group in self.optimizer.param_groups:
            group["lr"] = learning_rate(step, loop)
        batch = self.job.batch(self.generator, loop.batch_size, self.device)
        loss, logs = self.model(batch)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.trainable, loop.grad_clip if loop.grad_clip else float("inf"))
        self.optimizer.step()
        if self.ema is not None:
            with torch.no_grad():
                for shadow, p in zip(self.ema, self.module.parameters()):
                    shadow.lerp_(p.detach(), 1 - loop.ema_decay)
        return {"loss": loss.item(), "grad_norm": grad_norm.item(), **logs}

    def mean_over_ranks(self, means: dict[str, float]) -> dict[str, float]:
        """The log means over every rank, not rank 0's own batches only."""
        if self.world == 1:
            return means
        keys = sorted(means)
        values = torch.tensor([means[k] for k in keys], dtype=torch.float64)
        dist.all_reduce(values)
        return dict(zip(keys, (values / self.world).tolist()))

    def export_module(self) -> nn.Module:
        return self.module if self.ema is None else _copy_with(self.module, self.ema)

    def save_resume(self, step: int, seconds: float) -> None:
        tensors, groups = _optimizer_tensors(self.optimizer)
        tensors.update({f"model/{k}": v for k, v in self.module.state_dict().items()})
        if self.ema is not None:
            tensors.update({f"ema/{i}": v for i, v in enumerate(self.ema)})
        states = [self.generator.get_state()]
        if self.world > 1:
            gathered = [None] * self.world
            dist.all_gather_object(gathered, states[0])
            states = gathered
        if self.is_main:
            tensors.update({f"rng/{r}": s for r, s in enumerate(states)})
            save_checkpoint(self.resume_stem, tensors, f"{self.job.kind}_resume", self.job.config(),
                            {"step": step, "seconds": seconds, "param_groups": groups, "loop": asdict(self.loop),
                             "depends_on": self.depends_on})

    def keep(self, done: int, seconds) -> None:
        """After step ``done``: a snapshot (and a resume state) or a resume state alone, when one is due;
        ``seconds()`` gives the training time so far."""
        loop = self.loop
        if loop.snapshot_every and done % loop.snapshot_every == 0 and done < loop.steps:
            elapsed = seconds()
            if self.is_main:
                save_checkpoint(self.out / "snapshots" / f"step_{done:06d}", self.job.export(self.export_module()),
                                self.job.kind, self.job.config(), {"step": done, "seconds": elapsed})
            self.save_resume(done, elapsed)  # a crashed run resumes from its last snapshot
        elif loop.resume_every and done % loop.resume_every == 0 and done < loop.steps:
            self.save_resume(done, seconds())

    def finish(self, name: str, seconds: float, last_row: dict, logger: "_Logger | None") -> TrainResult:
        """The final resume state and checkpoint ``out/<name>``; the module back in eval mode."""
        loop = self.loop
        self.save_resume(loop.steps, seconds)
        path = self.out / f"{name}.safetensors"
        if self.is_main:
            meta = {"steps": loop.steps, "seconds": round(seconds, 2), "world_size": self.world,
                    "loop": asdict(loop), "torch_threads": torch.get_num_threads(), "last_log": last_row}
            path = save_checkpoint(self.out / name, self.job.export(self.export_module()), self.job.kind,
                                   self.job.config(), meta)
            logger.close()
        if self.world > 1:
            dist.barrier()
        self.module.eval()
        return TrainResult(path, seconds, loop.steps, last_row)


def _restore(stem: Path, job: TrainJob, loop: LoopConfig, module: nn.Module, optimizer: torch.optim.Optimizer,
             ema: list[torch.Tensor] | None, generator: torch.Generator, rank: int,
             depends_on: dict[str, str]) -> tuple[int, float]:
    """Load a resume state (weights, optimizer, EMA, this rank's batch stream) in place; returns the
    step it was saved at and the training seconds spent so far. Refuses a state written by another
    config or loop schedule (the step count may differ: a run may be extended), or on inputs
    (``depends_on``) that have changed since; a damaged or torn state is refused by the loader."""
    afresh = f"delete {stem.parent} (or pass resume=False) to start afresh"
    try:
        header = read_header(stem, kind=f"{job.kind}_resume")
        tensors = read_tensors(stem)
    except CheckpointError as err:
        raise CheckpointError(f"{err}; {afresh}") from err

    def schedule(settings: dict | None) -> dict | None:
        return None if settings is None else {k: v for k, v in settings.items() if k not in INCIDENTAL_LOOP_FIELDS}

    for field, ours, theirs in (("config", job.config(), header["config"]),
                                ("loop", schedule(asdict(loop)), schedule(header["meta"].get("loop")))):
        if json.loads(json.dumps(ours)) != theirs:
            raise CheckpointError(f"{stem}.json: field '{field}' differs from this run's; {afresh}")
    recorded = header["meta"].get("depends_on", {})
    for what in sorted(set(recorded) | set(depends_on)):
        if recorded.get(what) != depends_on.get(what):
            raise CheckpointError(f"{stem}.json: the run's input '{what}' has changed since this resume state was "
                                  f"written; {afresh}")
    load_state(module, tensors, stem, prefix="model/")
    _restore_optimizer(optimizer, tensors, header["meta"]["param_groups"])
    if ema is not None:
        for index, value in enumerate(ema):
            value.copy_(tensors[f"ema/{index}"])
    generator.set_state(tensors[f"rng/{rank}"] if f"rng/{rank}" in tensors else tensors["rng/0"])
    return header["meta"]["step"], header["meta"]["seconds"]


def file_sha256(path: str | Path) -> str:
    """sha256 (hex) of a file's bytes: how ``depends_on`` names an input (a checkpoint, a data file)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _copy_with(module: nn.Module, values: list[torch.Tensor]) -> nn.Module:
    """A deep copy of ``module`` whose parameters are ``values`` (the EMA weights)."""
    shipped = copy.deepcopy(module)
    with torch.no_grad():
        for p, v in zip(shipped.parameters(), values):
            p.copy_(v)
    return shipped
