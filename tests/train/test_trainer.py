"""train(): the loss falls, resume is exact, logs and snapshots land where promised, EMA, LR schedule.

Jobs are tiny: a WorldModelJob on 8 random 16 x 16 clips with a 4 x 4 latent (a ~65k-parameter
video DiT, ~30 ms a step), and a linear-regression job that records the weights it sees in
every forward pass (to check the EMA and the snapshots against a hand computation).
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import torch
from torch import nn

from gem4d_lite.checkpoints.io import CheckpointError, load_state, read_header, read_tensors
from gem4d_lite.data.clips import Clips
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.train.trainer import LoopConfig, learning_rate, train
from gem4d_lite.train.world_model_job import WorldModelJob

torch.set_num_threads(1)

INSTRUCTIONS = ["pick up the red block", "reach the blue target", "put the green block in the bin",
                "slide the yellow block to the red target"]
LOG_KEYS = {"step", "seconds", "lr", "loss", "grad_norm"}


# ----------------------------------------------------------------------------- helpers
def _clips(n: int = 8, frames: int = 3, size: int = 16, seed: int = 0) -> Clips:
    """Random-pixel clips; only rgb and instructions matter to the world-model job."""
    rng = np.random.default_rng(seed)
    return Clips(
        rgb=rng.integers(0, 256, (n, frames, size, size, 3), dtype=np.uint8),
        depth=np.ones((n, frames, size, size), np.float16),
        moving=np.zeros((n, frames, size, size), bool),
        moved_objects=np.zeros((n, frames, size, size), bool),
        gripper=np.zeros((n, frames, size, size), bool),
        cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (n, frames, 1, 1)),
        K=np.eye(3, dtype=np.float32),
        tracks=np.zeros((n, frames, 1, 2), np.float32),
        visible=np.ones((n, frames, 1), bool),
        track_moving=np.zeros((n, 1), bool),
        instructions=np.array([INSTRUCTIONS[i % len(INSTRUCTIONS)] for i in range(n)]),
        tasks=np.array(["pick_up_block"] * n),
        seeds=np.arange(n),
    )


def _world_config(variant: str = "none") -> WorldModelConfig:
    return WorldModelConfig(variant=variant, hidden=32, depth=2, heads=4, patch=2, latent_size=4, num_frames=2,
                            vocabulary=world_vocabulary(), instruction_length=12, mid_block=1,
                            geo_hidden=16, geo_depth=1, residual=False)  # random frames: no "change" to learn


def _world_job(variant: str = "none", model_seed: int = 0) -> WorldModelJob:
    """The same data every call (VAE seed 0); ``model_seed`` only sets the DiT's initial weights."""
    torch.manual_seed(0)
    vae = TinyVAE(latent_channels=4, widths=(8, 8, 8))
    targets = None
    if variant != "none":
        targets = torch.randn(8, 2 * (4 // 2) ** 2, 6, generator=torch.Generator().manual_seed(1))
    torch.manual_seed(model_seed)
    return WorldModelJob(_clips(), vae, _world_config(variant), geometry_targets=targets)


def _loop(**changes) -> LoopConfig:
    settings = dict(steps=6, batch_size=4, lr=3e-3, warmup_steps=3, log_every=1, progress=False)
    settings.update(changes)
    return LoopConfig(**settings)


def _rows(out) -> list[dict]:
    return json.loads((out / "log.json").read_text())


class _Regression(nn.Module):
    """y = x @ w + b with an MSE loss; ``seen`` holds a copy of the weights at every forward."""

    def __init__(self) -> None:
        super().__init__()
        self.linear = nn.Linear(3, 1)
        self.seen: list[list[torch.Tensor]] = []

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        self.seen.append([p.detach().clone() for p in self.parameters()])
        loss = (self.linear(batch["x"]).squeeze(-1) - batch["y"]).pow(2).mean()
        return loss, {"mse": loss.item()}


class _RegressionJob:
    """A minimal TrainJob: fit y = x . (1, -2, 3) + 0.5 from fresh Gaussian x."""

    kind = "toy"
    truth = torch.tensor([1.0, -2.0, 3.0])

    def __init__(self, seed: int = 0) -> None:
        torch.manual_seed(seed)
        self.module = _Regression()

    def batch(self, generator: torch.Generator, batch_size: int, device: torch.device) -> dict:
        x = torch.randn(batch_size, 3, generator=generator)
        return {"x": x.to(device), "y": (x @ self.truth + 0.5).to(device)}

    def config(self) -> dict:
        return {"inputs": 3}

    def export(self, module: nn.Module) -> dict[str, torch.Tensor]:
        return {k: v.clone() for k, v in module.linear.state_dict().items()}


def _manual_ema(history: list[list[torch.Tensor]], decay: float) -> list[torch.Tensor]:
    """EMA over weight versions history[0] (the init), history[1], ...: e <- decay e + (1 - decay) p."""
    ema = [p.clone() for p in history[0]]
    for params in history[1:]:
        ema = [decay * e + (1 - decay) * p for e, p in zip(ema, params)]
    return ema


# ----------------------------------------------------------------------------- training
def test_world_model_loss_falls_and_the_checkpoint_rebuilds_the_dit(tmp_path):
    job = _world_job()
    result = train(job, _loop(steps=30, warmup_steps=2, log_every=5), tmp_path)
    rows = _rows(tmp_path)
    assert [r["step"] for r in rows] == [5, 10, 15, 20, 25, 30]
    assert rows[-1]["loss"] < 0.75 * rows[0]["loss"], [r["loss"] for r in rows]
    assert all(math.isfinite(r["grad_norm"]) and r["grad_norm"] > 0 for r in rows)
    assert rows[-1]["loss"] == pytest.approx(rows[-1]["L_vid"])  # variant "none": L = L_vid

    assert result.checkpoint == tmp_path / "model.safetensors" and result.steps == 30
    assert result.last_log == rows[-1]
    header = read_header(tmp_path / "model", kind="world_model")
    assert header["meta"]["steps"] == 30 and header["meta"]["world_size"] == 1
    assert header["meta"]["loop"]["log_every"] == 5
    config = WorldModelConfig(**header["config"])
    assert config == job.settings
    video = config.build_video()
    load_state(video, read_tensors(tmp_path / "model"), tmp_path / "model")
    batch = job.batch(torch.Generator().manual_seed(9), 2, torch.device("cpu"))
    video.eval()
    args = (batch["noise"], batch["t"], batch["first"], batch["ids"])
    with torch.no_grad():
        shipped, trained = video(*args), job.module.video(*args)
    assert shipped.abs().max() > 0  # the zero-initialized output layer moved
    assert torch.equal(shipped, trained)


@pytest.mark.parametrize("variant", ["none", "dynamic"])
def test_resume_equals_one_uninterrupted_run(tmp_path, variant):
    loop = dict(warmup_steps=3, ema_decay=0.5)  # 3 warm-up steps: the 3-step run's schedule is the 6-step run's prefix
    straight = tmp_path / "straight"
    train(_world_job(variant), _loop(steps=6, **loop), straight)

    split = tmp_path / "split"
    train(_world_job(variant), _loop(steps=3, **loop), split)
    assert read_header(split / "resume", kind="world_model_resume")["meta"]["step"] == 3
    fresh = _world_job(variant, model_seed=123)  # different initial weights: resume must replace them
    train(fresh, _loop(steps=6, **loop), split, resume=True)

    a, b = read_tensors(straight / "model"), read_tensors(split / "model")
    assert set(a) == set(b)
    for name in a:
        assert torch.equal(a[name], b[name]), name
    raw_a, raw_b = read_tensors(straight / "resume"), read_tensors(split / "resume")
    assert set(raw_a) == set(raw_b)
    for name in raw_a:  # raw weights, EMA, optimizer moments and the batch stream's RNG state
        assert torch.equal(raw_a[name], raw_b[name]), name
    assert read_header(split / "resume")["meta"]["step"] == 6

    rows_a, rows_b = _rows(straight), _rows(split)  # the resumed run appends to the first run's log
    assert [r["step"] for r in rows_b] == [1, 2, 3, 4, 5, 6]
    for ra, rb in zip(rows_a, rows_b):
        assert ra["loss"] == rb["loss"] and ra["lr"] == rb["lr"] and ra["grad_norm"] == rb["grad_norm"]
    assert (split / "train_resumed.rrd").stat().st_size > 0


def test_a_crashed_run_resumes_from_its_last_snapshot_exactly(tmp_path):
    loop = dict(steps=6, snapshot_every=3, warmup_steps=1, min_lr_ratio=0.1)  # cosine decay over all 6 steps
    straight = tmp_path / "straight"
    train(_world_job(), _loop(**loop), straight)

    crashed = tmp_path / "crashed"
    job = _world_job()
    draw = job.batch
    calls = {"n": 0}

    def batch_then_crash(*args):
        calls["n"] += 1
        if calls["n"] == 5:
            raise RuntimeError("simulated crash at step 5")
        return draw(*args)

    job.batch = batch_then_crash
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(job, _loop(**loop), crashed)
    assert read_header(crashed / "resume")["meta"]["step"] == 3
    train(_world_job(model_seed=7), _loop(**loop), crashed, resume=True)
    a, b = read_tensors(straight / "model"), read_tensors(crashed / "model")
    for name in a:
        assert torch.equal(a[name], b[name]), name


def test_resume_refuses_a_run_with_another_config_or_schedule(tmp_path):
    train(_world_job(), _loop(steps=3), tmp_path)
    other = _world_job()
    other.settings.alpha = 0.5  # another objective
    with pytest.raises(CheckpointError, match="'config'"):
        train(other, _loop(steps=6), tmp_path, resume=True)
    with pytest.raises(CheckpointError, match="'loop'"):
        train(_world_job(), _loop(steps=6, lr=1e-3), tmp_path, resume=True)


def test_resume_without_a_resume_file_starts_from_scratch(tmp_path):
    train(_RegressionJob(), _loop(steps=4), tmp_path / "a")
    train(_RegressionJob(), _loop(steps=4), tmp_path / "b", resume=True)
    a, b = read_tensors(tmp_path / "a" / "model"), read_tensors(tmp_path / "b" / "model")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_from_another_kind_of_job_is_refused(tmp_path):
    train(_world_job(), _loop(steps=2), tmp_path)
    with pytest.raises(CheckpointError, match="'kind'") as info:
        train(_RegressionJob(), _loop(steps=4), tmp_path, resume=True)
    assert str(tmp_path / "resume.json") in str(info.value)


def test_logs_follow_the_cadence_and_average_the_steps_between_rows(tmp_path):
    every_step = tmp_path / "every"
    train(_world_job(), _loop(steps=5), every_step)
    out = tmp_path / "sparse"
    loop = _loop(steps=5, log_every=2)
    train(_world_job(), loop, out)

    rows = _rows(out)
    assert [r["step"] for r in rows] == [2, 4, 5]  # every log_every steps, and the last step
    for row in rows:
        assert LOG_KEYS | {"L_vid"} == set(row)
        assert row["lr"] == pytest.approx(learning_rate(row["step"] - 1, loop))
    assert [r["seconds"] for r in rows] == sorted(r["seconds"] for r in rows)
    singles = {r["step"]: r["loss"] for r in _rows(every_step)}
    assert rows[0]["loss"] == pytest.approx((singles[1] + singles[2]) / 2, rel=1e-6)
    assert rows[1]["loss"] == pytest.approx((singles[3] + singles[4]) / 2, rel=1e-6)
    assert rows[2]["loss"] == pytest.approx(singles[5], rel=1e-6)

    with open(out / "log.csv", newline="") as handle:
        table = list(csv.DictReader(handle))
    assert next(iter(table[0])) == "step"  # step is the first column
    assert [int(r["step"]) for r in table] == [2, 4, 5]
    for line, row in zip(table, rows):
        assert set(line) == set(row)
        assert all(float(line[k]) == pytest.approx(row[k]) for k in row)
    assert (out / "train.rrd").stat().st_size > 0
    assert not list(out.rglob("*.tmp"))


def test_final_checkpoint_name_and_files(tmp_path):
    train(_RegressionJob(), _loop(steps=2), tmp_path, name="toy_model")
    names = {p.name for p in tmp_path.iterdir()}
    assert {"toy_model.safetensors", "toy_model.json", "resume.safetensors", "resume.json",
            "log.csv", "log.json", "train.rrd"} <= names
    assert "model.safetensors" not in names
    assert read_header(tmp_path / "toy_model", kind="toy")["config"] == {"inputs": 3}


# ----------------------------------------------------------------------------- EMA and snapshots
def test_ema_ships_the_average_and_leaves_the_raw_weights_trained(tmp_path):
    decay = 0.6
    job = _RegressionJob()
    train(job, _loop(steps=6, ema_decay=decay, lr=0.05), tmp_path)
    history = job.module.seen + [[p.detach().clone() for p in job.module.parameters()]]
    assert len(history) == 7  # the init, then the weights after each of the 6 steps
    expected = _manual_ema(history, decay)
    shipped = read_tensors(tmp_path / "model")
    raw = job.module.linear.state_dict()
    for (name, value), ema in zip(raw.items(), expected):
        assert not torch.allclose(shipped[name], value, atol=1e-4), name  # EMA lags the raw weights
        torch.testing.assert_close(shipped[name], ema, rtol=1e-6, atol=1e-6)


def test_ema_world_model_export_differs_from_the_raw_dit(tmp_path):
    job = _world_job()
    train(job, _loop(steps=4, ema_decay=0.9), tmp_path)
    shipped = read_tensors(tmp_path / "model")
    raw = job.module.video.state_dict()
    assert set(shipped) == set(raw)
    moved = [n for n, p in job.module.video.named_parameters() if not torch.allclose(shipped[n], p, atol=1e-7)]
    assert len(moved) > len(raw) // 2


def test_snapshots_every_two_steps_hold_the_weights_of_that_step(tmp_path):
    job = _RegressionJob()
    train(job, _loop(steps=6, snapshot_every=2, lr=0.05), tmp_path)
    folder = tmp_path / "snapshots"
    assert sorted(p.name for p in folder.iterdir()) == [
        "step_000002.json", "step_000002.safetensors", "step_000004.json", "step_000004.safetensors"]
    for step in (2, 4):
        header = read_header(folder / f"step_{step:06d}", kind="toy")
        assert header["meta"]["step"] == step
        weight, bias = job.module.seen[step]  # what the forward of step index `step` saw: after `step` updates
        tensors = read_tensors(folder / f"step_{step:06d}")
        assert torch.equal(tensors["weight"], weight) and torch.equal(tensors["bias"], bias)
    assert not torch.equal(read_tensors(folder / "step_000002")["weight"], read_tensors(folder / "step_000004")["weight"])


def test_snapshots_of_an_ema_run_hold_the_ema(tmp_path):
    decay = 0.7  # not 0.5, where lerp weights decay and 1 - decay coincide
    job = _RegressionJob()
    train(job, _loop(steps=5, snapshot_every=3, ema_decay=decay, lr=0.05), tmp_path)
    expected = _manual_ema(job.module.seen[:4], decay)  # init + 3 updates
    tensors = read_tensors(tmp_path / "snapshots" / "step_000003")
    torch.testing.assert_close(tensors["weight"], expected[0], rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(tensors["bias"], expected[1], rtol=1e-6, atol=1e-6)


def test_world_model_snapshots(tmp_path):
    train(_world_job(), _loop(steps=6, snapshot_every=2), tmp_path)
    folder = tmp_path / "snapshots"
    assert sorted(p.name for p in folder.glob("*.safetensors")) == ["step_000002.safetensors", "step_000004.safetensors"]
    two, four = read_tensors(folder / "step_000002"), read_tensors(folder / "step_000004")
    final = read_tensors(tmp_path / "model")
    assert set(two) == set(final)
    assert any(not torch.equal(two[k], four[k]) for k in two)
    assert any(not torch.equal(four[k], final[k]) for k in four)


def test_gradient_clipping_bounds_the_update(tmp_path):
    # A huge-loss job: the log shows the norm before clipping, the gradients left behind are clipped.
    job = _RegressionJob()
    job.truth = torch.tensor([1e4, -1e4, 1e4])
    result = train(job, _loop(steps=1, grad_clip=0.5, warmup_steps=0), tmp_path)
    assert result.last_log["grad_norm"] > 1e3  # the logged norm is the norm before clipping
    grads_after = [p.grad for p in job.module.parameters()]
    total = torch.sqrt(sum(g.pow(2).sum() for g in grads_after))
    assert total == pytest.approx(0.5, rel=1e-4)


# ----------------------------------------------------------------------------- schedule and config
def test_learning_rate_warms_up_linearly_then_decays_to_the_floor():
    loop = LoopConfig(steps=100, lr=2e-3, warmup_steps=10, min_lr_ratio=0.1)
    warm = [learning_rate(s, loop) for s in range(10)]
    assert warm == pytest.approx([2e-3 * (s + 1) / 10 for s in range(10)])
    assert learning_rate(9, loop) == pytest.approx(2e-3)  # the peak, at the end of warm-up
    assert learning_rate(10, loop) == pytest.approx(2e-3)
    decay = [learning_rate(s, loop) for s in range(10, 101)]
    assert all(a > b for a, b in zip(decay, decay[1:]))
    assert learning_rate(55, loop) == pytest.approx(2e-3 * (0.1 + 0.9 * 0.5))  # half-way down the cosine
    assert learning_rate(100, loop) == pytest.approx(2e-4)  # lr * min_lr_ratio
    assert learning_rate(99, loop) > 2e-4
    assert learning_rate(500, loop) == pytest.approx(2e-4)  # stays at the floor past the end
    assert max(learning_rate(s, loop) for s in range(100)) == pytest.approx(2e-3)


def test_learning_rate_without_warmup_starts_at_the_peak():
    loop = LoopConfig(steps=4, lr=1.0, warmup_steps=0, min_lr_ratio=0.0)
    assert [learning_rate(s, loop) for s in range(5)] == pytest.approx([1.0, 0.5 + 0.5 * math.cos(math.pi / 4),
                                                                       0.5, 0.5 + 0.5 * math.cos(3 * math.pi / 4), 0.0])


def test_the_optimizer_uses_the_schedule(tmp_path):
    loop = _loop(steps=4, warmup_steps=2, lr=0.01, min_lr_ratio=0.5)
    train(_RegressionJob(), loop, tmp_path)
    assert [r["lr"] for r in _rows(tmp_path)] == pytest.approx([learning_rate(s, loop) for s in range(4)])
    groups = read_header(tmp_path / "resume")["meta"]["param_groups"]
    assert groups[0]["lr"] == pytest.approx(learning_rate(3, loop))


@pytest.mark.parametrize("bad", [dict(steps=0), dict(steps=-3), dict(batch_size=0), dict(ema_decay=1.0),
                                 dict(ema_decay=-0.1), dict(log_every=0), dict(grad_clip=-1.0),
                                 dict(snapshot_every=-2), dict(warmup_steps=-1)])
def test_loop_config_rejects_bad_values(bad):
    with pytest.raises(ValueError):
        LoopConfig(**bad)


def test_loop_config_accepts_edge_values():
    LoopConfig(steps=1, batch_size=1, ema_decay=0.0, log_every=1, grad_clip=0.0, snapshot_every=0, warmup_steps=0)
    LoopConfig(ema_decay=0.9999)
