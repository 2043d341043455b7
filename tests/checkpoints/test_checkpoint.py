"""Checkpoints: bit-exact round trip, atomic writes, and CheckpointError naming the file and field."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from gem4d_lite.checkpoints.io import (FORMAT_VERSION, CheckpointError, checkpoint_paths, load_state, prefixed,
                                       read_header, read_tensors, save_checkpoint, stored_precision, write_sealed)
from gem4d_lite.checkpoints.quantization import SCALE_SUFFIX

torch.set_num_threads(1)


class _Small(nn.Module):
    """A linear layer, a norm with a buffer-holding sibling, and an integer buffer."""

    def __init__(self, width: int = 5) -> None:
        super().__init__()
        self.linear = nn.Linear(3, width)
        self.norm = nn.BatchNorm1d(width)  # running_mean / running_var / num_batches_tracked buffers
        self.register_buffer("table", torch.arange(7, dtype=torch.int64))


def _randomized(seed: int = 0, width: int = 5) -> _Small:
    """A _Small whose every float tensor (parameters and buffers) is random, not its init value."""
    torch.manual_seed(seed)
    module = _Small(width)
    with torch.no_grad():
        for tensor in module.state_dict().values():
            if tensor.is_floating_point():
                tensor.copy_(torch.randn(tensor.shape))
        module.norm.num_batches_tracked.fill_(11)
    return module


def _save(tmp_path, module: nn.Module, kind: str = "vae", stem: str = "ckpt/model"):
    config = {"width": 5, "widths": [8, 8, 8], "name": "tiny"}
    meta = {"steps": 3, "seconds": 0.5}
    return save_checkpoint(tmp_path / stem, module.state_dict(), kind, config, meta), config, meta


def test_checkpoint_paths_accept_stem_or_either_file(tmp_path):
    expected = (tmp_path / "a" / "vae.safetensors", tmp_path / "a" / "vae.json")
    assert checkpoint_paths(tmp_path / "a" / "vae") == expected
    assert checkpoint_paths(tmp_path / "a" / "vae.json") == expected
    assert checkpoint_paths(str(tmp_path / "a" / "vae.safetensors")) == expected
    # a dot inside the name is not mistaken for a suffix
    assert checkpoint_paths(tmp_path / "step_1.5")[1].name == "step_1.5.json"


def test_round_trip_is_bit_exact(tmp_path):
    source = _randomized(seed=0)
    weights_path, config, meta = _save(tmp_path, source)
    assert weights_path == tmp_path / "ckpt" / "model.safetensors" and weights_path.is_file()

    header = read_header(tmp_path / "ckpt" / "model", kind="vae")
    assert set(header) == {"format_version", "kind", "config", "meta", "weights_sha256", "weights_bytes"}
    assert header["format_version"] == FORMAT_VERSION and header["kind"] == "vae"
    assert header["config"] == config
    assert {k: header["meta"][k] for k in meta} == meta

    tensors = read_tensors(weights_path)
    target = _randomized(seed=1)
    assert not torch.equal(target.linear.weight, source.linear.weight)
    load_state(target, tensors, weights_path)
    for (name, a), (name_b, b) in zip(source.state_dict().items(), target.state_dict().items()):
        assert name == name_b
        assert a.dtype == b.dtype, name
        assert torch.equal(a, b), name
    assert int(target.norm.num_batches_tracked) == 11


def test_prefixed_tensors_share_one_file(tmp_path):
    first, second = _randomized(seed=2), _randomized(seed=3)
    tensors = {**prefixed(first, "a/"), **prefixed(second, "b/")}
    save_checkpoint(tmp_path / "pair", tensors, "teacher", {})
    loaded = read_tensors(tmp_path / "pair")
    assert set(loaded) == set(tensors) and all(k.startswith(("a/", "b/")) for k in loaded)
    restored = _randomized(seed=4)
    load_state(restored, loaded, "pair", prefix="b/")
    assert torch.equal(restored.linear.weight, second.linear.weight)
    assert not torch.equal(restored.linear.weight, first.linear.weight)


def test_writes_are_atomic_and_overwrite_in_place(tmp_path):
    _save(tmp_path, _randomized(seed=0))
    newer = _randomized(seed=5)
    _save(tmp_path, newer)
    folder = tmp_path / "ckpt"
    assert sorted(p.name for p in folder.iterdir()) == ["model.json", "model.safetensors"]
    assert not list(tmp_path.rglob("*.tmp"))
    assert torch.equal(read_tensors(folder / "model")["linear.weight"], newer.linear.weight)


def test_half_stores_float16_and_loads_back_in_the_module_dtype(tmp_path):
    source = _randomized(seed=6)
    save_checkpoint(tmp_path / "full", source.state_dict(), "vae", {})
    save_checkpoint(tmp_path / "half", source.state_dict(), "vae", {}, precision="float16")
    stored = read_tensors(tmp_path / "half")
    assert stored["linear.weight"].dtype == torch.float16
    assert stored["table"].dtype == torch.int64 and torch.equal(stored["table"], source.table)
    assert read_header(tmp_path / "half")["meta"]["stored_dtype"] == "float16"
    assert read_header(tmp_path / "full")["meta"]["stored_dtype"] != "float16"
    half_bytes = (tmp_path / "half.safetensors").stat().st_size
    assert half_bytes < (tmp_path / "full.safetensors").stat().st_size
    target = _randomized(seed=7)
    load_state(target, stored, "half")
    assert target.linear.weight.dtype == torch.float32
    torch.testing.assert_close(target.linear.weight, source.linear.weight, rtol=1e-3, atol=1e-3)
    assert not torch.equal(target.linear.weight, source.linear.weight)  # rounded, so not bit-exact


def test_int8_rows_are_within_half_a_step_and_read_back_as_float(tmp_path):
    weight = torch.randn(64, 48) * torch.logspace(-3, 1, 64)[:, None]  # rows of very different scales
    module = torch.nn.Linear(48, 64)
    module.weight.data.copy_(weight)
    save_checkpoint(tmp_path / "q", module.state_dict(), "vae", {}, precision="int8")
    raw = load_file(str(tmp_path / "q.safetensors"))
    assert raw["weight"].dtype == torch.int8 and raw["weight"].abs().amax(dim=1).eq(127).all()
    assert raw["bias"].dtype == torch.float16  # a vector: too small to be worth quantizing
    step = weight.abs().amax(dim=1, keepdim=True) / 127
    loaded = read_tensors(tmp_path / "q")
    assert sorted(loaded) == ["bias", "weight"] and loaded["weight"].dtype == torch.float32
    assert ((loaded["weight"] - weight).abs() <= step / 2 + 1e-7).all()
    assert read_header(tmp_path / "q")["meta"]["stored_dtype"] == "int8 rows + float16"
    assert stored_precision(read_header(tmp_path / "q")) == "int8"
    # about one byte per weight, plus the safetensors header (names, dtypes, the config seal)
    assert (tmp_path / "q.safetensors").stat().st_size < 64 * 48 * 1.2 + 512


def test_int8_scales_that_do_not_fit_are_named(tmp_path):
    write_sealed(tmp_path / "bad", {"w": torch.zeros(4, 4, dtype=torch.int8), "w" + SCALE_SUFFIX: torch.ones(3)},
                 "vae", {}, {})
    with pytest.raises(CheckpointError, match=r"bad.safetensors.*'w'.*scales"):
        read_tensors(tmp_path / "bad")
    with pytest.raises(ValueError, match="precision"):
        save_checkpoint(tmp_path / "x", {"w": torch.ones(2)}, "vae", {}, precision="int4")


def test_tensors_are_detached_and_moved_to_cpu(tmp_path):
    weight = torch.randn(2, 3, requires_grad=True)
    view = torch.randn(4, 6)[:, ::2]  # not contiguous
    save_checkpoint(tmp_path / "x", {"w": weight * 2, "v": view}, "vae", {})
    loaded = read_tensors(tmp_path / "x")
    assert torch.equal(loaded["w"], (weight * 2).detach())
    assert torch.equal(loaded["v"], view)


def test_missing_files_raise(tmp_path):
    with pytest.raises(CheckpointError, match="not found") as info:
        read_header(tmp_path / "nothing")
    assert str(tmp_path / "nothing.json") in str(info.value)
    with pytest.raises(CheckpointError, match="not found") as info:
        read_tensors(tmp_path / "nothing")
    assert str(tmp_path / "nothing.safetensors") in str(info.value)
    # the JSON alone is not enough
    weights_path, _, _ = _save(tmp_path, _randomized())
    weights_path.unlink()
    read_header(weights_path)
    with pytest.raises(CheckpointError, match="not found"):
        read_tensors(weights_path)


@pytest.mark.parametrize("damage", ["truncate", "header_bytes", "empty", "garbage"])
def test_corrupt_weights_raise_naming_the_file(tmp_path, damage):
    weights_path, _, _ = _save(tmp_path, _randomized())
    data = weights_path.read_bytes()
    if damage == "truncate":
        damaged = data[: len(data) // 2]
    elif damage == "header_bytes":  # scramble the JSON header that follows the 8-byte length
        damaged = data[:8] + b"\xff" * 32 + data[40:]
    elif damage == "empty":
        damaged = b""
    else:
        damaged = b"this is not a safetensors file at all" * 3
    weights_path.write_bytes(damaged)
    with pytest.raises(CheckpointError, match="corrupt") as info:
        read_tensors(weights_path)
    assert str(weights_path) in str(info.value)


def _rewrite_header(config_path, **changes):
    header = json.loads(config_path.read_text())
    header.update(changes)
    config_path.write_text(json.dumps(header))


def test_wrong_format_version_raises_naming_the_field(tmp_path):
    weights_path, _, _ = _save(tmp_path, _randomized())
    _, config_path = checkpoint_paths(weights_path)
    _rewrite_header(config_path, format_version=FORMAT_VERSION + 1)
    with pytest.raises(CheckpointError, match="'format_version'") as info:
        read_header(weights_path)
    assert str(config_path) in str(info.value)
    assert str(FORMAT_VERSION + 1) in str(info.value)


def test_wrong_kind_raises_naming_the_field(tmp_path):
    weights_path, _, _ = _save(tmp_path, _randomized(), kind="vae")
    _, config_path = checkpoint_paths(weights_path)
    assert read_header(weights_path)["kind"] == "vae"  # kind=None accepts any kind
    with pytest.raises(CheckpointError, match="'kind'") as info:
        read_header(weights_path, kind="world_model")
    message = str(info.value)
    assert str(config_path) in message and "'vae'" in message and "'world_model'" in message


@pytest.mark.parametrize("field", ["format_version", "kind", "config"])
def test_missing_header_field_raises(tmp_path, field):
    weights_path, _, _ = _save(tmp_path, _randomized())
    _, config_path = checkpoint_paths(weights_path)
    header = json.loads(config_path.read_text())
    del header[field]
    config_path.write_text(json.dumps(header))
    with pytest.raises(CheckpointError, match=f"'{field}' is missing") as info:
        read_header(weights_path)
    assert str(config_path) in str(info.value)


@pytest.mark.parametrize("text", ["{not json", "[1, 2, 3]", "42", "null", '"a string"'])
def test_invalid_or_non_object_json_raises(tmp_path, text):
    weights_path, _, _ = _save(tmp_path, _randomized())
    _, config_path = checkpoint_paths(weights_path)
    config_path.write_text(text)
    with pytest.raises(CheckpointError) as info:
        read_header(weights_path)
    assert str(config_path) in str(info.value)


def test_missing_tensor_raises_naming_it(tmp_path):
    weights_path, _, _ = _save(tmp_path, _randomized())
    tensors = read_tensors(weights_path)
    del tensors["norm.running_var"]
    target = _randomized(seed=1)
    before = target.linear.weight.clone()
    with pytest.raises(CheckpointError, match="'norm.running_var' is missing") as info:
        load_state(target, tensors, weights_path)
    assert str(weights_path) in str(info.value)
    assert torch.equal(target.linear.weight, before)  # nothing was loaded before the check failed


def test_missing_prefixed_tensor_names_the_full_key(tmp_path):
    module = _randomized()
    save_checkpoint(tmp_path / "p", prefixed(module, "model/"), "vae", {})
    first = next(iter(module.state_dict()))
    with pytest.raises(CheckpointError, match=f"'ema/{first}' is missing"):
        load_state(_randomized(), read_tensors(tmp_path / "p"), "p", prefix="ema/")


def test_wrong_shape_raises_naming_the_tensor_and_both_shapes(tmp_path):
    weights_path, _, _ = _save(tmp_path, _randomized(width=5))
    target = _randomized(seed=1, width=6)
    with pytest.raises(CheckpointError, match="'linear.weight' has shape") as info:
        load_state(target, read_tensors(weights_path), weights_path)
    message = str(info.value)
    assert str(weights_path) in message and "(5, 3)" in message and "(6, 3)" in message


def test_extra_tensors_under_the_prefix_are_refused_and_other_prefixes_ignored(tmp_path):
    source = _randomized()
    tensors = {**source.state_dict(), "optim/0/exp_avg": torch.zeros(3)}
    save_checkpoint(tmp_path / "extra", tensors, "vae", {})
    target = _randomized(seed=1)
    with pytest.raises(CheckpointError, match=r"extra: tensor 'optim/0/exp_avg' is not part of the model"):
        load_state(target, read_tensors(tmp_path / "extra"), "extra")
    # a joint file read under one prefix: the other prefixes are other modules, not extras
    save_checkpoint(tmp_path / "joint", {**prefixed(source, "model/"), "optim/0/exp_avg": torch.zeros(3)}, "vae", {})
    load_state(target, read_tensors(tmp_path / "joint"), "joint", prefix="model/")
    assert torch.equal(target.linear.bias, source.linear.bias)
    deeper = {**prefixed(source, "model/"), "model/blocks.9.weight": torch.zeros(2)}
    save_checkpoint(tmp_path / "deeper", deeper, "vae", {})
    with pytest.raises(CheckpointError, match=r"'model/blocks.9.weight' is not part of the model"):
        load_state(target, read_tensors(tmp_path / "deeper"), "deeper", prefix="model/")


def test_an_int8_stored_video_dit_predicts_almost_the_same_velocity(tmp_path):
    from gem4d_lite.models.video_dit import VideoDiT

    torch.manual_seed(0)
    model = VideoDiT(4, 8, 3, hidden=64, depth=3, heads=4, mid_block=2).eval()
    with torch.no_grad():  # leave adaLN-Zero's zero init: give every weight a trained-looking spread
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    save_checkpoint(tmp_path / "q", model.state_dict(), "world_model", {}, precision="int8")
    copy = VideoDiT(4, 8, 3, hidden=64, depth=3, heads=4, mid_block=2).eval()
    load_state(copy, read_tensors(tmp_path / "q"), "q")
    g = torch.Generator().manual_seed(1)
    inputs = (torch.randn(2, 3, 4, 8, 8, generator=g), torch.rand(2, generator=g), torch.randn(2, 4, 8, 8, generator=g),
              torch.randint(0, 64, (2, 12), generator=g))
    with torch.no_grad():
        exact, stored = model(*inputs), copy(*inputs)
    relative = float((stored - exact).norm() / exact.norm())
    assert 0 < relative < 0.01, relative
