"""Checkpoint files: safetensors weights + a JSON config, written atomically (docs/design.md §4 Conventions).

A checkpoint ``<stem>`` is two files side by side:

- ``<stem>.safetensors``: the tensors (a flat ``name -> tensor`` dict, no pickles);
- ``<stem>.json``: ``{"format_version", "kind", "config", "meta"}``; ``kind`` says what the
  weights are (``"vae"``, ``"teacher"``, ``"depth_estimator"``, ``"world_model"``), ``config``
  is everything needed to rebuild the module, ``meta`` is free-form (training time, steps,
  metrics).

Weights can be stored narrower than they were trained (``precision``): ``"float16"``, or
``"int8"``: every weight matrix as int8 with one float32 scale per output row (symmetric,
``w ~= q * scale``, ``|w - q * scale| <= scale / 2``), the rest as float16
(:mod:`gem4d_lite.checkpoints.quantization`). ``read_tensors`` gives the dequantized tensors back,
so loading code never sees the storage format.

Integrity: the two files seal each other, so that nothing loads wrong.

- The weights file carries, in its safetensors metadata, the sha256 of its ``kind`` and
  ``config`` (``config_sha256``): a config edited after the save (depth, heads, residual,
  a reordered vocabulary) no longer matches the tensors it describes.
- The JSON carries the sha256 and size of the weights file (``weights_sha256``,
  ``weights_bytes``): a flipped bit, a damaged int8 scale or a renamed key is caught.
- Each file is written under a temporary name and renamed, the weights FIRST and the JSON
  LAST; a save killed between the two renames leaves new weights beside the old JSON, whose
  hash no longer matches: a torn pair is refused on load, never half-used.

Loading (:func:`read_tensors`, :func:`load_state`) checks the format version, the kind, both
hashes, that every int8 matrix has its scales and every scale its matrix, and every tensor
name and shape against the module, with no missing and no extra tensor under the prefix
being loaded. Each failure raises :class:`CheckpointError`: one line naming the file and
what is wrong. Each checkpoint read is logged with its weights' sha256 (:func:`read_log`), so that a result can
record what it was graded on (:mod:`gem4d_lite.checkpoints.provenance`).
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load as load_bytes
from safetensors.torch import load_file, save_file
from torch import nn

from gem4d_lite.checkpoints.quantization import PRECISIONS, SCALE_SUFFIX, dequantize_rows, narrowed

FORMAT_VERSION = 2  # 2: the files seal each other (weights_sha256 in the JSON, config_sha256 in the weights)


class CheckpointError(ValueError):
    """A checkpoint file is missing, corrupt or does not match what the caller expects."""


_READ_LOG: dict[Path, str] = {}  # every checkpoint this process has read: resolved stem -> weights sha256


def read_log() -> dict[Path, str]:
    """The checkpoints read so far by this process (resolved stem -> the weights' sha256), a copy
    (:mod:`gem4d_lite.checkpoints.provenance` turns it into a result's ``graded_on``)."""
    return dict(_READ_LOG)


def checkpoint_paths(stem: str | Path) -> tuple[Path, Path]:
    """(weights path, config path) of a checkpoint stem (``a/b/vae`` -> ``a/b/vae.safetensors``, ``a/b/vae.json``)."""
    stem = Path(stem)
    if stem.suffix in (".safetensors", ".json"):
        stem = stem.with_suffix("")
    return stem.with_name(stem.name + ".safetensors"), stem.with_name(stem.name + ".json")


def config_sha256(kind: str, config: dict[str, Any]) -> str:
    """The sha256 (hex) of a checkpoint's kind and config, as canonical JSON (sorted keys)."""
    canonical = json.dumps({"kind": kind, "config": config}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()


def _write_atomically(path: Path, write) -> None:
    """``write(tmp_path)``, then rename over ``path`` (removing the temporary file on failure)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def save_checkpoint(stem: str | Path, tensors: dict[str, torch.Tensor], kind: str, config: dict[str, Any],
                    meta: dict[str, Any] | None = None, precision: str = "float32") -> Path:
    """Write ``tensors`` and the JSON header atomically, each sealing the other; returns the weights path.

    ``precision`` (one of PRECISIONS) narrows the stored floating tensors to keep tiny_data small:
    ``"float16"`` (teachers, depth estimator, video encoder), ``"int8"`` (the shipped world models);
    :func:`read_tensors` widens them back. ``meta["stored_dtype"]`` records the choice.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
    tensors = {name: t.detach().to("cpu").contiguous() for name, t in tensors.items()}
    if any(name.endswith(SCALE_SUFFIX) for name in tensors):
        raise ValueError(f"tensor names may not end in {SCALE_SUFFIX!r} (reserved for int8 scales)")
    config = json.loads(json.dumps(config))  # what the JSON will hold (tuples become lists)
    return write_sealed(stem, narrowed(tensors, precision), kind, config,
                        {**(meta or {}), "stored_dtype": PRECISIONS[precision]})


def write_sealed(stem: str | Path, stored: dict[str, torch.Tensor], kind: str, config: dict[str, Any],
                 meta: dict[str, Any]) -> Path:
    """Write already-stored tensors (int8 scales included) and their header: weights first, JSON last."""
    weights_path, config_path = checkpoint_paths(stem)
    weights_path.parent.mkdir(parents=True, exist_ok=True)
    metadata = {"kind": kind, "config_sha256": config_sha256(kind, config)}
    _write_atomically(weights_path, lambda tmp: save_file(stored, str(tmp), metadata=metadata))
    data = weights_path.read_bytes()
    header = {"format_version": FORMAT_VERSION, "kind": kind, "config": config, "meta": meta,
              "weights_sha256": hashlib.sha256(data).hexdigest(), "weights_bytes": len(data)}
    _write_atomically(config_path, lambda tmp: tmp.write_text(json.dumps(header, indent=1, sort_keys=True)))
    return weights_path


def stored_precision(header: dict[str, Any]) -> str:
    """The ``precision`` a checkpoint was saved with (from its header's meta["stored_dtype"])."""
    stored = header.get("meta", {}).get("stored_dtype", "as trained")
    return {label: name for name, label in PRECISIONS.items()}.get(stored, "float32")


HEADER_FIELDS = ("format_version", "kind", "config", "meta", "weights_sha256", "weights_bytes")


def read_header(stem: str | Path, kind: str | None = None) -> dict[str, Any]:
    """The JSON header of a checkpoint, checked for format version, fields and (optionally) kind."""
    _, config_path = checkpoint_paths(stem)
    if not config_path.is_file():
        raise CheckpointError(f"{config_path}: checkpoint config not found")
    try:
        header = json.loads(config_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CheckpointError(f"{config_path}: not valid JSON ({err})") from err
    if not isinstance(header, dict):
        raise CheckpointError(f"{config_path}: expected a JSON object, got {type(header).__name__}")
    if "format_version" in header and header["format_version"] != FORMAT_VERSION:
        hint = (" (an older, unsealed checkpoint: re-save it with gem4d_lite.checkpoints.io.upgrade_checkpoint)"
                if header["format_version"] == 1 else "")
        raise CheckpointError(f"{config_path}: field 'format_version' is {header['format_version']}, "
                              f"this code reads {FORMAT_VERSION}{hint}")
    for field in HEADER_FIELDS:
        if field not in header:
            raise CheckpointError(f"{config_path}: field '{field}' is missing")
    if kind is not None and header["kind"] != kind:
        raise CheckpointError(f"{config_path}: field 'kind' is {header['kind']!r}, expected {kind!r}")
    return header


def _safetensors_metadata(data: bytes) -> dict[str, str]:
    """The ``__metadata__`` of a safetensors file's bytes (8-byte little-endian length, then JSON)."""
    (length,) = struct.unpack("<Q", data[:8])
    return json.loads(data[8 : 8 + length]).get("__metadata__") or {}


def read_stored(stem: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """(the tensors as stored, int8 scales included; the header), after every integrity check.

    Refuses, naming the file: a missing file, a weights file whose sha256 or size is not the one
    its JSON recorded (a damaged file or a torn save), and a config that is not the one the weights
    were saved with.
    """
    weights_path, config_path = checkpoint_paths(stem)
    if not weights_path.is_file():
        raise CheckpointError(f"{weights_path}: checkpoint weights not found")
    header = read_header(stem)
    data = weights_path.read_bytes()
    if len(data) != header["weights_bytes"] or hashlib.sha256(data).hexdigest() != header["weights_sha256"]:
        raise CheckpointError(f"{weights_path}: corrupt or torn: its sha256 is not the one {config_path.name} "
                              f"recorded ({len(data)} bytes, {header['weights_bytes']} recorded)")
    try:
        stored = load_bytes(data)
        metadata = _safetensors_metadata(data)
    except (SafetensorError, OSError, ValueError, RuntimeError, struct.error) as err:
        raise CheckpointError(f"{weights_path}: corrupt safetensors file ({err})") from err
    if metadata.get("config_sha256") != config_sha256(header["kind"], header["config"]):
        raise CheckpointError(f"{config_path}: field 'config' (or 'kind') is not the one "
                              f"{weights_path.name} was saved with")
    _READ_LOG[weights_path.resolve().with_suffix("")] = header["weights_sha256"]
    return stored, header


def read_tensors(stem: str | Path) -> dict[str, torch.Tensor]:
    """The tensors of a checkpoint, int8 matrices dequantized; damage raises CheckpointError naming the file."""
    weights_path, _ = checkpoint_paths(stem)
    stored, _ = read_stored(stem)
    tensors = {}
    for name in stored:
        if name.endswith(SCALE_SUFFIX) and name[: -len(SCALE_SUFFIX)] not in stored:
            raise CheckpointError(f"{weights_path}: int8 scales '{name}' have no matrix")
    for name, t in stored.items():
        if name.endswith(SCALE_SUFFIX):
            continue
        scale = stored.get(name + SCALE_SUFFIX)
        if t.dtype == torch.int8 and scale is None:
            raise CheckpointError(f"{weights_path}: int8 tensor '{name}' has no scales '{name}{SCALE_SUFFIX}'")
        if scale is not None:
            if t.dtype != torch.int8 or scale.shape != t.shape[:1]:
                raise CheckpointError(f"{weights_path}: tensor '{name}' has int8 scales of shape "
                                      f"{tuple(scale.shape)} for a {t.dtype} tensor of shape {tuple(t.shape)}")
            t = dequantize_rows(t, scale)
        tensors[name] = t
    return tensors


def upgrade_checkpoint(stem: str | Path) -> Path:
    """Re-save a format-1 (unsealed) checkpoint as format 2 with the same stored tensors, bit for bit."""
    weights_path, config_path = checkpoint_paths(stem)
    header = json.loads(config_path.read_text())
    if header.get("format_version") != 1:
        raise CheckpointError(f"{config_path}: field 'format_version' is {header.get('format_version')}, "
                              f"upgrade reads 1")
    return write_sealed(stem, load_file(str(weights_path)), header["kind"], header["config"], header.get("meta", {}))


def load_state(module: nn.Module, tensors: dict[str, torch.Tensor], source: str | Path, prefix: str = "") -> None:
    """Copy ``tensors[prefix + name]`` into ``module``'s state, checking names and shapes first.

    Every tensor of the module must be there with its shape, and no other tensor may sit under
    ``prefix`` (with ``prefix=""``, none at all): a checkpoint of a deeper model, or a config
    that names fewer blocks than the file holds, is refused.
    """
    state = module.state_dict()
    for name, value in state.items():
        key = prefix + name
        if key not in tensors:
            raise CheckpointError(f"{source}: tensor '{key}' is missing")
        if tuple(tensors[key].shape) != tuple(value.shape):
            raise CheckpointError(
                f"{source}: tensor '{key}' has shape {tuple(tensors[key].shape)}, the model expects {tuple(value.shape)}")
    extra = sorted(key for key in tensors if key.startswith(prefix) and key[len(prefix):] not in state)
    if extra:
        more = f" and {len(extra) - 1} more" if len(extra) > 1 else ""
        raise CheckpointError(f"{source}: tensor '{extra[0]}'{more} is not part of the model being loaded")
    module.load_state_dict({name: tensors[prefix + name].to(state[name].dtype) for name in state})


def prefixed(module: nn.Module, prefix: str) -> dict[str, torch.Tensor]:
    """``module.state_dict()`` with every name prefixed (for several modules in one file)."""
    return {prefix + name: t for name, t in module.state_dict().items()}
