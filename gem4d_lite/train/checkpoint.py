"""Checkpoints: safetensors weights + a JSON config, written atomically (DESIGN.md section 4).

A checkpoint ``<stem>`` is two files side by side:

- ``<stem>.safetensors``: the tensors (a flat ``name -> tensor`` dict, no pickles);
- ``<stem>.json``: ``{"format_version", "kind", "config", "meta"}``; ``kind`` says what the
  weights are (``"vae"``, ``"teacher"``, ``"depth_estimator"``, ``"world_model"``), ``config``
  is everything needed to rebuild the module, ``meta`` is free-form (training time, steps,
  metrics).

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


def save_checkpoint(stem: str | Path, tensors: dict[str, torch.Tensor], kind: str, config: dict[str, Any],
                    meta: dict[str, Any] | None = None, half: bool = False) -> Path:
    """Write ``tensors`` and the JSON header atomically; returns the weights path.

    ``half=True`` stores floating tensors as float16 (the shipped world models and teachers, to
    keep tiny_data small); :func:`load_state` casts them back to the module's dtype.
    """
    weights_path, config_path = checkpoint_paths(stem)
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {name: t.detach().to("cpu").contiguous() for name, t in tensors.items()}
    if half:
        tensors = {name: t.half() if t.is_floating_point() else t for name, t in tensors.items()}
    header = {"format_version": FORMAT_VERSION, "kind": kind, "config": config,
              "meta": {**(meta or {}), "stored_dtype": "float16" if half else "as trained"}}
    tmp_weights = weights_path.with_name(weights_path.name + ".tmp")
    tmp_config = config_path.with_name(config_path.name + ".tmp")
    save_file(tensors, str(tmp_weights))
    tmp_config.write_text(json.dumps(header, indent=1, sort_keys=True))
    os.replace(tmp_weights, weights_path)
    os.replace(tmp_config, config_path)
    return weights_path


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
        return load_file(str(weights_path))
    except (SafetensorError, OSError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{weights_path}: corrupt safetensors file ({err})") from err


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
