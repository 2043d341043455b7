"""Load shipped (or freshly trained) checkpoints into ready-to-use modules in eval mode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from gem4d_lite.checkpoints.io import CheckpointError, load_state, read_header, read_tensors
from gem4d_lite.data.images import to_model_images
from gem4d_lite.models.depth_estimator import DepthEstimator, DepthEstimatorConfig
from gem4d_lite.models.teacher import GeometryTeacher, TeacherConfig
from gem4d_lite.models.vae import TinyVAE, VAEConfig
from gem4d_lite.models.video_dit import VideoDiT
from gem4d_lite.models.video_encoder import VideoEncoder, VideoEncoderConfig
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.paths import tiny_data_dir


def checkpoint_dir() -> Path:
    """tiny_data/checkpoints, where the shipped checkpoints live."""
    return tiny_data_dir() / "checkpoints"


def _build(stem: str | Path, kind: str, make) -> tuple[nn.Module, dict]:
    header = read_header(stem, kind=kind)
    try:
        module = make(header["config"])
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"{stem}.json: field 'config' does not describe a {kind} ({err})") from err
    load_state(module, read_tensors(stem), f"{stem}.safetensors")
    return module.eval(), header


def load_vae(stem: str | Path | None = None) -> TinyVAE:
    """The tiny VAE (default: the shipped one)."""
    stem = stem or checkpoint_dir() / "vae"
    config = lambda c: VAEConfig(c["latent_channels"], tuple(c["widths"]), c["kl_weight"]).build()
    return _build(stem, "vae", config)[0]


def load_teacher(flavor_or_stem: str | Path = "dynamic") -> GeometryTeacher:
    """A geometry teacher: ``"dynamic"`` / ``"static"`` (shipped) or a checkpoint stem."""
    stem = checkpoint_dir() / f"teacher_{flavor_or_stem}" if flavor_or_stem in ("dynamic", "static") else flavor_or_stem
    module, _ = _build(stem, "teacher", lambda c: TeacherConfig(**c).build())
    for p in module.parameters():
        p.requires_grad_(False)
    return module


def load_depth_estimator(stem: str | Path | None = None) -> DepthEstimator:
    """The evaluation depth estimator (default: the shipped one)."""
    stem = stem or checkpoint_dir() / "depth_estimator"
    return _build(stem, "depth_estimator", lambda c: DepthEstimatorConfig(tuple(c["widths"])).build())[0]


def load_video_encoder(stem: str | Path | None = None) -> VideoEncoder:
    """The FVD-lite feature extractor (default: the shipped one), frozen, in eval mode."""
    stem = stem or checkpoint_dir() / "video_encoder"
    module = _build(stem, "video_encoder", lambda c: VideoEncoderConfig(tuple(c["widths"]), c["hidden"],
                                                                         c["feature_dim"]).build())[0]
    for p in module.parameters():
        p.requires_grad_(False)
    return module


def world_model_stem(variant: str, seed: int = 0) -> Path:
    """Path stem of a shipped world model, e.g. tiny_data/checkpoints/world_dynamic_s0."""
    return checkpoint_dir() / f"world_{variant}_s{seed}"


def load_world_model(stem: str | Path) -> tuple[VideoDiT, WorldModelConfig, dict]:
    """(video DiT in eval mode, its config, the checkpoint's meta) of a world-model checkpoint."""
    holder: dict = {}

    def make(c: dict) -> VideoDiT:
        holder["config"] = WorldModelConfig.from_record(c)
        return holder["config"].build_video()

    video, header = _build(stem, "world_model", make)
    return video, holder["config"], header["meta"]


def depth_function(stem: str | Path | None = None, batch: int = 64):
    """The evaluation depth estimator as a plain function: uint8 frames (F, H, W, 3) -> meters (F, H, W).

    For AIDS's ``depth_source="estimator"`` (``eval.aids_evaluate.run_on_episode(..., depth_fn=...)``).
    """
    estimator = load_depth_estimator(stem)

    def estimate(frames: np.ndarray) -> np.ndarray:
        frames = np.asarray(frames)
        with torch.no_grad():
            out = [estimator.predict(to_model_images(frames[i : i + batch])) for i in range(0, len(frames), batch)]
        return torch.cat(out).numpy().astype(np.float32)

    return estimate
