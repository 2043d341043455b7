"""train() under torchrun: two gloo ranks on CPU stay identical, draw different batches, rank 0 writes alone.

The test writes a small training script, launches it with ``python -m torch.distributed.run
--nproc_per_node=2`` and reads back what each rank saved: its initial and final weights and
the batches it drew. Rank 1 starts from different initial weights (DDP must broadcast rank 0's)
and trains into a different output folder (which must stay absent: rank 1 writes nothing).
The result must also equal a single-process run on both ranks' batches concatenated, which is
what averaging the gradients of two equal-sized batches amounts to.
"""

from __future__ import annotations

import json
import os
import runpy
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from gem4d_lite.checkpoints.io import read_header, read_tensors
from gem4d_lite.train.trainer import train

torch.set_num_threads(1)

pytestmark = pytest.mark.xdist_group("ddp")  # one worker runs torchrun once for every test of the module

REPO = Path(__file__).resolve().parents[2]
STEPS = 4

SCRIPT = textwrap.dedent('''
    """Two-rank DDP run of a tiny world-model job (written by tests/train/test_ddp.py)."""
    import os
    import sys
    from pathlib import Path

    import numpy as np
    import torch
    import torch.distributed as dist

    from gem4d_lite.models.vae import TinyVAE
    from gem4d_lite.data.clips import Clips
    from gem4d_lite.train.trainer import LoopConfig, train
    from gem4d_lite.data.vocabulary import world_vocabulary
    from gem4d_lite.train.world_model_job import WorldModelConfig, WorldModelJob

    torch.set_num_threads(1)
    STEPS = 4


    def build_job(model_seed):
        """8 random clips (the same on every rank), a tiny DiT initialized from model_seed."""
        n, f, s = 8, 3, 16
        rng = np.random.default_rng(0)
        clips = Clips(rgb=rng.integers(0, 256, (n, f, s, s, 3), dtype=np.uint8),
                      depth=np.ones((n, f, s, s), np.float16), moving=np.zeros((n, f, s, s), bool),
                      moved_objects=np.zeros((n, f, s, s), bool),
                      gripper=np.zeros((n, f, s, s), bool),
                      cam0_T_cam=np.tile(np.eye(4, dtype=np.float32), (n, f, 1, 1)), K=np.eye(3, dtype=np.float32),
                      tracks=np.zeros((n, f, 1, 2), np.float32), visible=np.ones((n, f, 1), bool),
                      track_moving=np.zeros((n, 1), bool),
                      instructions=np.array(["pick up the red block", "reach the blue target"] * (n // 2)),
                      tasks=np.array(["pick_up_block"] * n), seeds=np.arange(n))
        torch.manual_seed(0)
        vae = TinyVAE(latent_channels=4, widths=(8, 8, 8))
        config = WorldModelConfig(variant="none", hidden=32, depth=2, heads=4, patch=2, latent_size=4, num_frames=2,
                                  vocabulary=world_vocabulary(), instruction_length=12, mid_block=1)
        torch.manual_seed(model_seed)
        return WorldModelJob(clips, vae, config)


    def loop():
        return LoopConfig(steps=STEPS, batch_size=4, lr=3e-3, warmup_steps=2, log_every=2, snapshot_every=2,
                          seed=0, progress=False)


    def main(root):
        rank = int(os.environ["RANK"])
        job = build_job(model_seed=rank)  # different initial weights per rank: DDP must broadcast rank 0's
        initial = {k: v.clone() for k, v in job.module.state_dict().items()}
        drawn = []
        draw = job.batch

        def recording_batch(generator, batch_size, device):
            batch = draw(generator, batch_size, device)
            drawn.append({k: v.clone() for k, v in batch.items()})
            return batch

        job.batch = recording_batch
        out = root / ("out" if rank == 0 else f"out_rank{rank}")
        result = train(job, loop(), out)
        torch.save({"rank": dist.get_rank(), "world": dist.get_world_size(), "initial": initial,
                    "final": {k: v.clone() for k, v in job.module.state_dict().items()}, "batches": drawn,
                    "checkpoint": str(result.checkpoint)}, root / f"rank{rank}.pt")
        dist.barrier()
        dist.destroy_process_group()


    if __name__ == "__main__":
        main(Path(sys.argv[1]))
''')


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _BothStreams:
    """A job whose batch is rank 0's and rank 1's batches concatenated (the single-process reference)."""

    def __init__(self, job, seed: int) -> None:
        self.inner, self.kind, self.module = job, job.kind, job.module
        self.rank1 = torch.Generator().manual_seed(seed + 1000)

    def batch(self, generator, batch_size, device):
        a, b = self.inner.batch(generator, batch_size, device), self.inner.batch(self.rank1, batch_size, device)
        return {k: torch.cat([a[k], b[k]]) for k in a}

    def config(self):
        return self.inner.config()

    def export(self, module):
        return self.inner.export(module)


@pytest.fixture(scope="module")
def ddp_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("ddp")
    script = root / "ddp_train.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(
        [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}
    for name in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        env.pop(name, None)
    command = [sys.executable, "-m", "torch.distributed.run", "--nnodes=1", "--nproc_per_node=2",
               "--master_addr=127.0.0.1", f"--master_port={_free_port()}", str(script), str(root)]
    done = subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"torchrun failed:\n{done.stdout[-3000:]}\n{done.stderr[-5000:]}"
    ranks = [torch.load(root / f"rank{r}.pt", weights_only=False) for r in (0, 1)]
    return root, script, ranks


@pytest.mark.slow
def test_replicas_stay_identical_and_train(ddp_run):
    _, _, (r0, r1) = ddp_run
    assert (r0["rank"], r0["world"], r1["rank"], r1["world"]) == (0, 2, 1, 2)
    # rank 1 began from other weights; DDP broadcast rank 0's, so both end identical
    assert any(not torch.equal(r0["initial"][k], r1["initial"][k]) for k in r0["initial"])
    assert set(r0["final"]) == set(r1["final"])
    for name in r0["final"]:
        assert torch.equal(r0["final"][name], r1["final"][name]), name
    changed = [k for k in r0["final"] if not torch.equal(r0["final"][k], r0["initial"][k])]
    assert len(changed) > len(r0["final"]) // 2


@pytest.mark.slow
def test_ranks_draw_their_own_batch_streams(ddp_run):
    _, script, (r0, r1) = ddp_run
    assert len(r0["batches"]) == len(r1["batches"]) == STEPS
    first0, first1 = r0["batches"][0], r1["batches"][0]
    assert not torch.equal(first0["noise"], first1["noise"])
    assert not torch.equal(first0["t"], first1["t"])
    # each stream is the job's batch() under seed + 1000 * rank
    job = runpy.run_path(str(script), run_name="ddp_reference")["build_job"](0)
    for rank, record in enumerate((r0, r1)):
        generator = torch.Generator().manual_seed(0 + 1000 * rank)
        for step, batch in enumerate(record["batches"]):
            expected = job.batch(generator, 4, torch.device("cpu"))
            for key in expected:
                assert torch.equal(batch[key], expected[key]), (rank, step, key)


@pytest.mark.slow
def test_rank_zero_alone_writes_checkpoint_logs_and_snapshots(ddp_run):
    root, _, (r0, r1) = ddp_run
    out = root / "out"
    assert not (root / "out_rank1").exists()  # rank 1 created nothing, not even its folder
    assert {"model.safetensors", "model.json", "resume.safetensors", "resume.json", "log.csv", "log.json",
            "train.rrd", "snapshots"} <= {p.name for p in out.iterdir()}
    assert sorted(p.name for p in (out / "snapshots").glob("*.safetensors")) == ["step_000002.safetensors"]
    assert Path(r0["checkpoint"]) == out / "model.safetensors"
    meta = read_header(out / "model", kind="world_model")["meta"]
    assert meta["world_size"] == 2 and meta["steps"] == STEPS
    rows = json.loads((out / "log.json").read_text())
    assert [r["step"] for r in rows] == [2, 4]
    assert (out / "train.rrd").stat().st_size > 0
    shipped = read_tensors(out / "model")
    for name, value in shipped.items():
        assert torch.equal(value, r0["final"]["video." + name]), name


@pytest.mark.slow
def test_resume_state_holds_every_ranks_stream(ddp_run, tmp_path):
    root, script, _ = ddp_run
    tensors = read_tensors(root / "out" / "resume")
    job = runpy.run_path(str(script), run_name="ddp_reference")["build_job"](0)
    for rank in (0, 1):
        generator = torch.Generator().manual_seed(1000 * rank)
        for _ in range(STEPS):
            job.batch(generator, 4, torch.device("cpu"))
        assert torch.equal(tensors[f"rng/{rank}"], generator.get_state()), rank
    assert not torch.equal(tensors["rng/0"], tensors["rng/1"])


@pytest.mark.slow
def test_ddp_equals_one_process_on_both_ranks_batches(ddp_run, tmp_path):
    _, script, (r0, _) = ddp_run
    namespace = runpy.run_path(str(script), run_name="ddp_reference")
    job = namespace["build_job"](0)
    assert all(torch.equal(v, r0["initial"][k]) for k, v in job.module.state_dict().items())
    loop = namespace["loop"]()
    train(_BothStreams(job, loop.seed), loop, tmp_path / "reference")
    reference = job.module.state_dict()
    worst = max((reference[k] - r0["final"][k]).abs().max().item() for k in reference)
    assert worst < 1e-5, worst
    assert max((reference[k] - r0["initial"][k]).abs().max().item() for k in reference) > 1e-3
