"""Checkpoints: sealed safetensors + JSON files, their narrower storage, and the loaders of the shipped models.

- :mod:`.io`: ``save_checkpoint`` / ``read_header`` / ``read_tensors`` / ``load_state`` (the two files seal
  each other; every failure is a :class:`CheckpointError` naming the file);
- :mod:`.quantization`: float16 and per-row int8 storage (``quantize_rows`` / ``dequantize_rows``);
- :mod:`.loaders`: ``load_vae``, ``load_teacher``, ``load_depth_estimator``, ``load_video_encoder``,
  ``load_world_model``: ready-to-use modules in eval mode, built from the configs in :mod:`gem4d_lite.models`;
- :mod:`.links`: ``link_checkpoints``, the shipped checkpoints linked into a study's or a rebuild's folder;
- :mod:`.provenance`: the record of the checkpoints a result was graded on (``stamp``) and whether they have been
  replaced since (``result_status``).

Loading for inference imports ``models`` and ``data``, never ``train``.
"""

from gem4d_lite.checkpoints.io import (FORMAT_VERSION, CheckpointError, checkpoint_paths, load_state, read_header,
                                       read_tensors, save_checkpoint, stored_precision, upgrade_checkpoint)
from gem4d_lite.checkpoints.loaders import (checkpoint_dir, depth_function, load_depth_estimator, load_teacher,
                                            load_vae, load_video_encoder, load_world_model, world_model_stem)
from gem4d_lite.checkpoints.quantization import PRECISIONS, dequantize_rows, quantize_rows

__all__ = [
    "FORMAT_VERSION",
    "CheckpointError",
    "checkpoint_paths",
    "load_state",
    "read_header",
    "read_tensors",
    "save_checkpoint",
    "stored_precision",
    "upgrade_checkpoint",
    "checkpoint_dir",
    "depth_function",
    "load_depth_estimator",
    "load_teacher",
    "load_vae",
    "load_video_encoder",
    "load_world_model",
    "world_model_stem",
    "PRECISIONS",
    "dequantize_rows",
    "quantize_rows",
]
