"""Checkpoints cannot load wrong: damage, torn saves, edited configs and stale inputs are refused.

Every case works on a copy of a shipped checkpoint (or a small one written here) and expects one
CheckpointError line that names the file and what is wrong. ``DAMAGE_CASES`` also feeds the
"Checkpoints" table of docs/bad_inputs.md (a test below keeps the two in sync).
"""

from __future__ import annotations

import json
import shutil
import struct
import textwrap
from pathlib import Path

import pytest
import torch
from torch import nn

from gem4d_lite.checkpoints import io as ckpt
from gem4d_lite.checkpoints import loaders
from gem4d_lite.checkpoints.io import (CheckpointError, checkpoint_paths, read_stored, read_tensors, save_checkpoint,
                                       write_sealed)
from gem4d_lite.checkpoints.quantization import SCALE_SUFFIX
from gem4d_lite.tiny_data import check_manifest, write_manifest
from gem4d_lite.train.trainer import LoopConfig, train

torch.set_num_threads(1)
SHIPPED = loaders.checkpoint_dir()
DOC = Path(__file__).resolve().parents[2] / "docs" / "bad_inputs.md"
LOADERS = {"vae": loaders.load_vae, "teacher_dynamic": loaders.load_teacher,
           "depth_estimator": loaders.load_depth_estimator, "video_encoder": loaders.load_video_encoder,
           "world_none_s0": loaders.load_world_model}


def _copy(name: str, folder: Path) -> Path:
    """A copy of the shipped checkpoint ``name``; returns its stem."""
    for path in checkpoint_paths(SHIPPED / name):
        shutil.copy(path, folder / path.name)
    return folder / name


def _tensor_span(weights: Path, name: str) -> tuple[int, int]:
    """(first byte, end byte) of tensor ``name``'s data inside a safetensors file."""
    data = weights.read_bytes()
    (length,) = struct.unpack("<Q", data[:8])
    start, end = json.loads(data[8 : 8 + length])[name]["data_offsets"]
    return 8 + length + start, 8 + length + end


def _xor(weights: Path, start: int, count: int, mask: int = 0xFF) -> None:
    data = bytearray(weights.read_bytes())
    for i in range(start, start + count):
        data[i] ^= mask
    weights.write_bytes(bytes(data))


def _edit_config(stem: Path, **changes) -> None:
    _, config_path = checkpoint_paths(stem)
    header = json.loads(config_path.read_text())
    header["config"].update(changes)
    config_path.write_text(json.dumps(header))


def _first_key(stem: Path, part: str) -> str:
    stored, _ = read_stored(stem)
    return next(k for k in sorted(stored) if part in k)


# --- the damages the issue found loading silently, each on a copy of a shipped checkpoint -------------------

def _xor_qkv(stem: Path) -> None:
    start, end = _tensor_span(checkpoint_paths(stem)[0], _first_key(stem, "qkv.weight"))
    _xor(checkpoint_paths(stem)[0], start, min(4096, end - start))


def _corrupt_row_scales(stem: Path) -> None:
    start, _ = _tensor_span(checkpoint_paths(stem)[0], _first_key(stem, SCALE_SUFFIX))
    _xor(checkpoint_paths(stem)[0], start, 8, mask=0x5A)  # two float32 scales


def _flip_vae_exponent(stem: Path) -> None:
    start, _ = _tensor_span(checkpoint_paths(stem)[0], _first_key(stem, "weight"))
    _xor(checkpoint_paths(stem)[0], start + 3, 1, mask=0x40)  # the exponent's top bit of one float32


def _rename_scale_key(stem: Path) -> None:
    weights = checkpoint_paths(stem)[0]
    data = weights.read_bytes()
    at = data.index(b".int8_row_scale")
    weights.write_bytes(data[:at + 1] + b"J" + data[at + 2:])  # ".int8_row_scale" -> ".Jnt8_row_scale"


DAMAGE_CASES = {
    "4 KiB XOR in the int8 `qkv` weights of a world model": ("world_none_s0", _xor_qkv, "corrupt or torn"),
    "two float32 int8 row scales corrupted": ("world_none_s0", _corrupt_row_scales, "corrupt or torn"),
    "one exponent bit flipped in the VAE": ("vae", _flip_vae_exponent, "corrupt or torn"),
    "one header byte renaming an `.int8_row_scale` key": ("world_none_s0", _rename_scale_key, "corrupt or torn"),
    "world-model JSON: depth 6 -> 4": ("world_none_s0", lambda s: _edit_config(s, depth=4), "field 'config'"),
    "world-model JSON: heads 4 -> 8": ("world_none_s0", lambda s: _edit_config(s, heads=8), "field 'config'"),
    "world-model JSON: residual false": ("world_none_s0", lambda s: _edit_config(s, residual=False),
                                         "field 'config'"),
    "world-model JSON: a reordered vocabulary": (
        "world_none_s0",
        lambda s: _edit_config(s, vocabulary=list(reversed(json.loads(s.with_suffix(".json").read_text())
                                                           ["config"]["vocabulary"]))),
        "field 'config'"),
}


@pytest.mark.parametrize("case", list(DAMAGE_CASES))
def test_each_damage_the_issue_found_is_refused_at_load(tmp_path, case):
    name, damage, message = DAMAGE_CASES[case]
    stem = _copy(name, tmp_path)
    LOADERS[name](stem)  # the undamaged copy loads
    damage(stem)
    with pytest.raises(CheckpointError, match=message) as info:
        LOADERS[name](stem)
    assert str(tmp_path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("name", list(LOADERS))
def test_a_flipped_byte_in_each_kind_of_shipped_checkpoint_is_caught(tmp_path, name):
    stem = _copy(name, tmp_path)
    weights = checkpoint_paths(stem)[0]
    _xor(weights, weights.stat().st_size // 2, 1, mask=0x01)  # one bit, in the middle of the tensor data
    with pytest.raises(CheckpointError, match="corrupt or torn") as info:
        LOADERS[name](stem)
    assert str(weights) in str(info.value)


def test_the_shipped_checkpoints_are_sealed():
    for config_path in sorted(SHIPPED.glob("*.json")):
        if config_path.name != "training_times.json":
            read_stored(config_path.with_suffix(""))  # raises on any broken seal


# --- the structural checks behind the hashes ----------------------------------------------------------------

def test_an_int8_matrix_without_its_scales_is_refused(tmp_path):
    write_sealed(tmp_path / "q", {"w": torch.ones(4, 4, dtype=torch.int8)}, "vae", {}, {})
    with pytest.raises(CheckpointError, match=r"q.safetensors: int8 tensor 'w' has no scales"):
        read_tensors(tmp_path / "q")


def test_scales_without_their_matrix_are_refused(tmp_path):
    write_sealed(tmp_path / "q", {"w": torch.ones(4, 4), "v" + SCALE_SUFFIX: torch.ones(4)}, "vae", {}, {})
    with pytest.raises(CheckpointError, match=rf"int8 scales 'v{SCALE_SUFFIX}' have no matrix"):
        read_tensors(tmp_path / "q")


def test_a_shipped_world_model_with_a_shallower_config_is_refused_even_when_resealed(tmp_path):
    """A config re-saved WITH a valid seal but fewer blocks than the file holds: the extra blocks are refused."""
    stem = _copy("world_none_s0", tmp_path)
    stored, header = read_stored(stem)
    write_sealed(stem, stored, header["kind"], {**header["config"], "depth": 4}, header["meta"])
    with pytest.raises(CheckpointError, match=r"tensor 'blocks\.4\..*' and \d+ more is not part of the model"):
        loaders.load_world_model(stem)


# --- saves that cannot tear ---------------------------------------------------------------------------------

def _save_killed_before_the_json(monkeypatch, stem: Path, tensors: dict) -> None:
    """save_checkpoint killed between renaming the weights and renaming the JSON."""
    real = ckpt._write_atomically

    def killed(path: Path, write) -> None:
        if path.suffix == ".json":
            raise KeyboardInterrupt  # the process dies here
        real(path, write)

    monkeypatch.setattr(ckpt, "_write_atomically", killed)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(stem, tensors, "vae", {"width": 3})
    monkeypatch.setattr(ckpt, "_write_atomically", real)


def test_a_torn_save_is_caught_on_load(tmp_path, monkeypatch):
    save_checkpoint(tmp_path / "m", {"w": torch.zeros(3)}, "vae", {"width": 3})
    _save_killed_before_the_json(monkeypatch, tmp_path / "m", {"w": torch.ones(3)})
    assert not list(tmp_path.glob("*.tmp"))  # no temporary file left behind
    with pytest.raises(CheckpointError, match=r"m.safetensors: corrupt or torn"):
        read_tensors(tmp_path / "m")


class _Line(nn.Module):
    """y = w x + b fitted to a fixed line: a job small enough to train in milliseconds."""

    def __init__(self) -> None:
        super().__init__()
        self.fit = nn.Linear(1, 1)

    def forward(self, batch):
        x, y = batch
        loss = ((self.fit(x) - y) ** 2).mean()
        return loss, {}


class _LineJob:
    kind = "line"

    def __init__(self, crash_at: int | None = None) -> None:
        torch.manual_seed(0)
        self.module = _Line()
        self.calls, self.crash_at = 0, crash_at

    def batch(self, generator, batch_size, device):
        if self.calls == self.crash_at:
            raise KeyboardInterrupt  # killed while drawing this step's batch
        self.calls += 1
        x = torch.rand(batch_size, 1, generator=generator)
        return x, 3 * x + 1

    def config(self) -> dict:
        return {"line": True}

    def export(self, module):
        return module.state_dict()


def _loop(**changes) -> LoopConfig:
    return LoopConfig(**{"steps": 6, "batch_size": 4, "warmup_steps": 1, "log_every": 1, "progress": False,
                         **changes})


def test_a_killed_run_resumes_by_default_without_duplicate_log_rows(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        train(_LineJob(crash_at=5), _loop(resume_every=2), tmp_path / "killed")  # dies after logging step 5
    logged = [row["step"] for row in json.loads((tmp_path / "killed" / "log.json").read_text())]
    assert logged == [1, 2, 3, 4, 5]  # the resume state is at step 4
    train(_LineJob(), _loop(resume_every=2), tmp_path / "killed")
    train(_LineJob(), _loop(resume_every=2), tmp_path / "straight")
    rows = json.loads((tmp_path / "killed" / "log.json").read_text())
    assert [row["step"] for row in rows] == [1, 2, 3, 4, 5, 6]
    csv_steps = [line.split(",")[0] for line in (tmp_path / "killed" / "log.csv").read_text().splitlines()[1:]]
    assert csv_steps == ["1", "2", "3", "4", "5", "6"]
    a, b = read_tensors(tmp_path / "killed" / "model"), read_tensors(tmp_path / "straight" / "model")
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_resume_refuses_when_an_input_the_run_depends_on_changed(tmp_path):
    train(_LineJob(), _loop(), tmp_path, depends_on={"vae": "a" * 64, "data": "b" * 64})
    with pytest.raises(CheckpointError, match=r"input 'vae' has changed.*delete .* to start afresh"):
        train(_LineJob(), _loop(), tmp_path, depends_on={"vae": "c" * 64, "data": "b" * 64})  # a finished run
    with pytest.raises(CheckpointError, match=r"input 'teacher' has changed"):
        train(_LineJob(), _loop(), tmp_path, depends_on={"vae": "a" * 64, "data": "b" * 64, "teacher": "d" * 64})
    train(_LineJob(), _loop(), tmp_path, depends_on={"vae": "c" * 64, "data": "b" * 64}, resume=False)  # afresh


def test_a_torn_resume_state_is_refused_in_one_line(tmp_path, monkeypatch):
    train(_LineJob(), _loop(steps=4), tmp_path)
    module = _Line()
    _save_killed_before_the_json(monkeypatch, tmp_path / "resume", {"model/fit.weight": module.fit.weight})
    with pytest.raises(CheckpointError, match=r"resume.safetensors: corrupt or torn.*delete .* to start afresh"):
        train(_LineJob(), _loop(steps=4), tmp_path)


@pytest.mark.slow
def test_a_world_model_recipe_records_what_it_depends_on(tmp_path):
    from gem4d_lite.studies.recipes import ensure_data, train_world_model

    out = tmp_path / "ckpt"
    out.mkdir()
    for name in ("vae", "teacher_dynamic"):
        _copy(name, out)
    ensure_data(tmp_path / "cache", quick=True)
    train_world_model(tmp_path / "cache", out, "dynamic", steps=2, quick=True, progress=False, val_clips=2)
    resume = json.loads((tmp_path / "cache" / "runs" / "world_dynamic_s0" / "resume.json").read_text())
    assert set(resume["meta"]["depends_on"]) == {"data", "vae", "teacher"}
    assert resume["meta"]["depends_on"]["vae"] == json.loads((out / "vae.json").read_text())["weights_sha256"]


# --- the manifest ---------------------------------------------------------------------------------------------

def test_the_manifest_check_fails_on_a_changed_file_of_the_same_size(tmp_path):
    (tmp_path / "a.bin").write_bytes(b"\x00" * 64)
    (tmp_path / "b.bin").write_bytes(b"\x01" * 64)
    write_manifest(tmp_path)
    assert check_manifest(tmp_path) == []
    _xor(tmp_path / "a.bin", 10, 1)  # same size: only the sha256 can tell
    (tmp_path / "c.bin").write_bytes(b"new")
    (tmp_path / "b.bin").unlink()
    assert sorted(check_manifest(tmp_path)) == ["changed: a.bin", "missing: b.bin", "not in the manifest: c.bin"]


# --- the docs ----------------------------------------------------------------------------------------------------

# the other cases, each asserted by a test above: (what was done, the test, what is raised or done)
RESUME_CASES = [
    ("an int8 matrix without its scales (a sealed file)", "test_an_int8_matrix_without_its_scales_is_refused",
     "<stem>.safetensors: int8 tensor 'w' has no scales 'w.int8_row_scale'"),
    ("int8 scales without their matrix (a sealed file)", "test_scales_without_their_matrix_are_refused",
     "<stem>.safetensors: int8 scales 'v.int8_row_scale' have no matrix"),
    ("a world model re-sealed with depth 4 while its file holds 6 blocks",
     "test_a_shipped_world_model_with_a_shallower_config_is_refused_even_when_resealed",
     "<stem>.safetensors: tensor 'blocks.4.adaLN_modulation.1.bias' and 19 more is not part of the model being "
     "loaded"),
    ("save_checkpoint killed between the weights' rename and the JSON's", "test_a_torn_save_is_caught_on_load",
     "<stem>.safetensors: corrupt or torn: its sha256 is not the one <stem>.json recorded (... bytes, ... recorded)"),
    ("a run started again after it was killed", "test_a_killed_run_resumes_by_default_without_duplicate_log_rows",
     "resumes from its last resume state (every 200 steps, every snapshot, the end); no log row twice"),
    ("a finished or killed run started again after its VAE, teacher or data changed",
     "test_resume_refuses_when_an_input_the_run_depends_on_changed",
     "<run>/resume.json: the run's input 'vae' has changed since this resume state was written; delete <run> "
     "(or pass resume=False) to start afresh"),
    ("a torn resume state", "test_a_torn_resume_state_is_refused_in_one_line",
     "<run>/resume.safetensors: corrupt or torn: ...; delete <run> (or pass resume=False) to start afresh"),
]


def checkpoints_section(folder: Path) -> str:
    """The "## Checkpoints" section of docs/bad_inputs.md: each DAMAGE_CASES damage done to a copy of a
    shipped checkpoint in ``folder`` and the line its loader raises, then RESUME_CASES."""
    rows = ["| bad input | what is raised (CheckpointError; the CLI prints it as one `gem4d-lite: error:` line) |",
            "|---|---|"]
    for case, (name, damage, _) in DAMAGE_CASES.items():
        stem = _copy(name, folder)
        damage(stem)
        try:
            LOADERS[name](stem)
            raise AssertionError(f"{case}: loaded")
        except CheckpointError as err:
            message = str(err).replace(str(folder), "<copy>")
        rows.append(f"| {case} | `{message}` |")
    rows += [f"| {what} | `{message}` (`{test}`) |" for what, test, message in RESUME_CASES]
    intro = ("Every load checks the seal between a checkpoint's two files (the weights' sha256 recorded in the JSON, "
             "the config's sha256 recorded in the weights), then that every int8 matrix has its scales, and every "
             "tensor name and shape against the model, with nothing extra under the prefix being loaded "
             "(`gem4d_lite/checkpoints/io.py`). Generated from `DAMAGE_CASES` and `RESUME_CASES` in "
             "`tests/checkpoints/test_checkpoint_integrity.py` (rewrite it with "
             "`python tests/checkpoints/test_checkpoint_integrity.py`).")
    return "## Checkpoints\n\n" + textwrap.fill(intro, 110) + "\n\n" + "\n".join(rows) + "\n"


def _section(text: str, heading: str) -> str:
    start = text.index(heading + "\n")
    following = text.find("\n## ", start + len(heading))
    return (text[start:] if following < 0 else text[start:following]).strip("\n") + "\n"


def test_the_checkpoints_table_of_the_docs_is_generated_from_the_cases(tmp_path):
    assert {test for _, test, _ in RESUME_CASES} <= set(globals())
    assert _section(DOC.read_text(), "## Checkpoints") == checkpoints_section(tmp_path), (
        "docs/bad_inputs.md is out of date: run python tests/checkpoints/test_checkpoint_integrity.py")


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        section = checkpoints_section(Path(tmp))
    text = DOC.read_text()
    if "## Checkpoints\n" in text:
        old = _section(text, "## Checkpoints")
        text = text.replace(old, section)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    DOC.write_text(text)
    print(f"wrote {DOC}")
