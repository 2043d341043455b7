"""`gem4d-lite train all --quick`: the one command that rebuilds every checkpoint, end to end (smoke
sizes: 8 training clips, 3 steps per model), and what it writes."""

from __future__ import annotations

import json

import pytest
import torch

from gem4d_lite import cli
from gem4d_lite.train.checkpoint import read_header
from gem4d_lite.train.loaders import load_depth_estimator, load_teacher, load_vae, load_world_model
from gem4d_lite.train.recipes import WORLD_MODEL_PLAN

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory):
    root = tmp_path_factory.mktemp("rebuild")
    code = cli.main(["train", "all", "--quick", "--cache", str(root / "cache"), "--out", str(root / "ckpt"),
                     "--no-progress"])
    assert code == 0
    return root / "ckpt"


@pytest.mark.slow
def test_train_all_quick_writes_every_checkpoint_with_its_time(rebuilt, capsys):
    names = ["vae", "teacher_dynamic", "teacher_static", "depth_estimator"] + [
        f"world_{v}_s{s}" for v, s in WORLD_MODEL_PLAN]
    times = json.loads((rebuilt / "training_times.json").read_text())
    assert sorted(times) == sorted(names) and all(t > 0 for t in times.values())
    for name in names:
        assert (rebuilt / f"{name}.safetensors").stat().st_size > 0, name
    assert WORLD_MODEL_PLAN.count(("none", 2)) == 1 and WORLD_MODEL_PLAN.count(("dynamic", 2)) == 1


@pytest.mark.slow
def test_rebuilt_checkpoints_load_and_carry_their_validation_numbers(rebuilt):
    vae = load_vae(rebuilt / "vae")
    assert read_header(rebuilt / "vae")["meta"]["val_psnr_db"] > 0
    for flavor in ("dynamic", "static"):
        teacher = load_teacher(rebuilt / f"teacher_{flavor}")
        assert not any(p.requires_grad for p in teacher.parameters())  # frozen
        meta = read_header(rebuilt / f"teacher_{flavor}")["meta"]
        assert {"depth_abs_rel", "rotation_error_deg", "translation_error_cm", "motion_iou"} <= set(meta["val"])
        assert meta["stored_dtype"] == "float16"
    load_depth_estimator(rebuilt / "depth_estimator")
    assert "abs_rel" in read_header(rebuilt / "depth_estimator")["meta"]["val"]
    video, config, meta = load_world_model(rebuilt / "world_dynamic_s0")
    assert config.variant == "dynamic" and meta["steps"] == 3
    assert {"psnr", "copy_first_psnr", "tracking", "zero_motion_tracking"} <= set(meta["val"])
    first = torch.zeros(1, 4, 16, 16)
    assert video(torch.zeros(1, 8, 4, 16, 16), torch.ones(1), first, torch.zeros(1, 12, dtype=torch.long)).shape == (
        1, 8, 4, 16, 16)
    assert vae.latent_channels == config.latent_channels
