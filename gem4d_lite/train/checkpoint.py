"""Checkpoints: safetensors weights + a JSON config, written atomically (DESIGN.md section 4).

A checkpoint ``<stem>`` is two files side by side:

- ``<stem>.safetensors``: the tensors (a flat ``name -> tensor`` dict, no pickles);
- ``<stem>.json``: ``{"format_version", "kind", "config", "meta"}``; ``kind`` says what the
  weights are (``"vae"``, ``"teacher"``, ``"depth_estimator"``, ``"world_model"``), ``config``
  is everything needed to rebuild the module, ``meta`` is free-form (training time, steps,
  metrics).

Weights can be stored narrower than they were trained (``precision``): ``"float16"``, or
``"int8"``: every weight matrix as int8 with one float32 scale per output row (symmetric,
``w ~= q * scale``, ``|w - q * scale| <= scale / 2``), the rest as float16. ``read_tensors``
gives the dequantized tensors back, so loading code never sees the storage format.

Both are written to a temporary name and renamed, so a crash never leaves half a file.
Loading checks the format version, the kind, and every tensor name and shape against the
module, and raises :class:`CheckpointError` naming the file and the field that disagrees.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file is missing, corrupt or does not match what the caller expects."""


def checkpoint_paths(stem: str | Path) -> tuple[Path, Path]:
    """(weights path, config path) of a checkpoint stem (``a/b/vae`` -> ``a/b/vae.safetensors``, ``a/b/vae.json``)."""
    stem = Path(stem)
    if stem.suffix in (".safetensors", ".json"):
        stem = stem.with_suffix("")
    return stem.with_name(stem.name + ".safetensors"), stem.with_name(stem.name + ".json")


PRECISIONS = {"float32": "as trained", "float16": "float16", "int8": "int8 rows + float16"}
SCALE_SUFFIX = ".int8_row_scale"  # key of the per-row scales of an int8-stored tensor
INT8_MIN_NUMEL = 1024  # smaller tensors (biases, norms, embeddings of a few rows) stay float16


def quantize_rows(weight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Symmetric per-row int8: (R, ...) float -> (q int8 (R, ...) in [-127, 127], scale float32 (R,)).

    ``scale = max |row| / 127``, so every row uses the full int8 range and ``q * scale`` is within
    ``scale / 2`` of the weight.
    """
    rows = weight.detach().reshape(weight.shape[0], -1).float()
    scale = rows.abs().amax(dim=1).clamp_min(1e-12) / 127
    q = torch.round(rows / scale[:, None]).clamp(-127, 127).to(torch.int8)
    return q.reshape(weight.shape), scale


def dequantize_rows(q: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`quantize_rows`: int8 (R, ...) and float32 (R,) -> float32 (R, ...)."""
    return (q.reshape(q.shape[0], -1).float() * scale[:, None]).reshape(q.shape)


def _narrowed(tensors: dict[str, torch.Tensor], precision: str) -> dict[str, torch.Tensor]:
    """The tensors as stored under ``precision`` (integer tensors are never changed)."""
    if precision == "float32":
        return tensors
    out = {}
    for name, t in tensors.items():
        if not t.is_floating_point():
            out[name] = t
        elif precision == "int8" and t.dim() >= 2 and t.numel() >= INT8_MIN_NUMEL:
            out[name], out[name + SCALE_SUFFIX] = quantize_rows(t)
        else:
            out[name] = t.half()
    return out


def save_checkpoint(stem: str | Path, tensors: dict[str, torch.Tensor], kind: str, config: dict[str, Any],
                    meta: dict[str, Any] | None = None, precision: str = "float32") -> Path:
    """Write ``tensors`` and the JSON header atomically; returns the weights path.

    ``precision`` (one of PRECISIONS) narrows the stored floating tensors to keep tiny_data small:
    ``"float16"`` (teachers, depth estimator, video encoder), ``"int8"`` (the shipped world models);
    :func:`read_tensors` widens them back. ``meta["stored_dtype"]`` records the choice.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
    weights_path, config_path = checkpoint_paths(stem)
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {name: t.detach().to("cpu").contiguous() for name, t in tensors.items()}
    if any(name.endswith(SCALE_SUFFIX) for name in tensors):
        raise ValueError(f"tensor names may not end in {SCALE_SUFFIX!r} (reserved for int8 scales)")
    tensors = _narrowed(tensors, precision)
    header = {"format_version": FORMAT_VERSION, "kind": kind, "config": config,
              "meta": {**(meta or {}), "stored_dtype": PRECISIONS[precision]}}
    tmp_weights = weights_path.with_name(weights_path.name + ".tmp")
    tmp_config = config_path.with_name(config_path.name + ".tmp")
    save_file(tensors, str(tmp_weights))
    tmp_config.write_text(json.dumps(header, indent=1, sort_keys=True))
    os.replace(tmp_weights, weights_path)
    os.replace(tmp_config, config_path)
    return weights_path


def stored_precision(header: dict[str, Any]) -> str:
    """The ``precision`` a checkpoint was saved with (from its header's meta["stored_dtype"])."""
    stored = header.get("meta", {}).get("stored_dtype", "as trained")
    return {label: name for name, label in PRECISIONS.items()}.get(stored, "float32")


def read_header(stem: str | Path, kind: str | None = None) -> dict[str, Any]:
    """The JSON header of a checkpoint, checked for format version and (optionally) kind."""
    _, config_path = checkpoint_paths(stem)
    if not config_path.is_file():
        raise CheckpointError(f"{config_path}: checkpoint config not found")
    try:
        header = json.loads(config_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{config_path}: not valid JSON ({err})") from err
    if not isinstance(header, dict):
        raise CheckpointError(f"{config_path}: expected a JSON object, got {type(header).__name__}")
    for field in ("format_version", "kind", "config"):
        if field not in header:
            raise CheckpointError(f"{config_path}: field '{field}' is missing")
    if header["format_version"] != FORMAT_VERSION:
        raise CheckpointError(
            f"{config_path}: field 'format_version' is {header['format_version']}, this code reads {FORMAT_VERSION}")
    if kind is not None and header["kind"] != kind:
        raise CheckpointError(f"{config_path}: field 'kind' is {header['kind']!r}, expected {kind!r}")
    return header


def read_tensors(stem: str | Path) -> dict[str, torch.Tensor]:
    """The tensors of a checkpoint; a corrupt or missing file raises CheckpointError naming it."""
    weights_path, _ = checkpoint_paths(stem)
    if not weights_path.is_file():
        raise CheckpointError(f"{weights_path}: checkpoint weights not found")
    try:
        stored = load_file(str(weights_path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{weights_path}: corrupt safetensors file ({err})") from err
    tensors = {}
    for name, t in stored.items():
        if name.endswith(SCALE_SUFFIX):
            continue
        scale = stored.get(name + SCALE_SUFFIX)
        if scale is not None:
            if t.dtype != torch.int8 or scale.shape != t.shape[:1]:
                raise CheckpointError(f"{weights_path}: tensor '{name}' has int8 scales of shape "
                                      f"{tuple(scale.shape)} for a {t.dtype} tensor of shape {tuple(t.shape)}")
            t = dequantize_rows(t, scale)
        tensors[name] = t
    return tensors


def load_state(module: nn.Module, tensors: dict[str, torch.Tensor], source: str | Path, prefix: str = "") -> None:
    """Copy ``tensors[prefix + name]`` into ``module``'s state, checking names and shapes first."""
    state = module.state_dict()
    for name, value in state.items():
        key = prefix + name
        if key not in tensors:
            raise CheckpointError(f"{source}: tensor '{key}' is missing")
        if tuple(tensors[key].shape) != tuple(value.shape):
            raise CheckpointError(
                f"{source}: tensor '{key}' has shape {tuple(tensors[key].shape)}, the model expects {tuple(value.shape)}")
    module.load_state_dict({name: tensors[prefix + name].to(state[name].dtype) for name in state})


def prefixed(module: nn.Module, prefix: str) -> dict[str, torch.Tensor]:
    """``module.state_dict()`` with every name prefixed (for several modules in one file)."""
    return {prefix + name: t for name, t in module.state_dict().items()}
