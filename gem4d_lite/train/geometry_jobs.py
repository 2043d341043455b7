"""Training jobs of the geometry teacher and of the evaluation depth estimator."""

from __future__ import annotations

from dataclasses import asdict

import torch
from torch import nn

from gem4d_lite.data.clips import Clips
from gem4d_lite.data.images import to_model_images
from gem4d_lite.models.depth_estimator import DepthEstimator, DepthEstimatorConfig
from gem4d_lite.models.teacher import GeometryTeacher, TeacherConfig, teacher_loss
from gem4d_lite.train.jobs import random_indices


class _TeacherLoss(nn.Module):
    def __init__(self, teacher: GeometryTeacher) -> None:
        super().__init__()
        self.teacher = teacher

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        return teacher_loss(self.teacher(batch["rgb"]), batch["depth"], batch["moving"], batch["cam0_T_cam"])


class TeacherJob:
    """Clips -> a geometry teacher predicting depth, motion mask and relative camera pose."""

    kind = "teacher"

    def __init__(self, clips: Clips, config: TeacherConfig | None = None) -> None:
        self.settings = config or TeacherConfig()
        self.clips = clips
        self.teacher = self.settings.build()
        self.module = _TeacherLoss(self.teacher)

    def batch(self, generator: torch.Generator, batch_size: int, device: torch.device) -> dict:
        index = random_indices(generator, len(self.clips), batch_size).numpy()
        return {"rgb": to_model_images(self.clips.rgb[index]).to(device),
                "depth": torch.from_numpy(self.clips.depth[index].astype("float32")).to(device),
                "moving": torch.from_numpy(self.clips.moving[index]).to(device),
                "cam0_T_cam": torch.from_numpy(self.clips.cam0_T_cam[index]).to(device)}

    def config(self) -> dict:
        return asdict(self.settings)

    def export(self, module: nn.Module) -> dict[str, torch.Tensor]:
        return module.teacher.state_dict()


def gradient_matching_loss(residual: torch.Tensor, scales: int = 3) -> torch.Tensor:
    """Multi-scale gradient matching (MegaDepth / MiDaS) of a log-depth residual (B, H, W).

    Mean |d/dx r| + |d/dy r| of r = log d_pred - log d_true, at full resolution and subsampled by
    2, 4, ... (``scales`` levels), averaged over the levels. It is 0 for any constant r (a global
    scale error of the depth) and punishes edges that are blurred or misplaced, which a per-pixel
    L1 barely notices because edges are few pixels.
    """
    if residual.ndim != 3:
        raise ValueError(f"residual must be (B, H, W), got shape {tuple(residual.shape)}")
    total = residual.new_zeros(())
    for level in range(scales):
        r = residual[:, :: 2**level, :: 2**level]
        total = total + (r[:, :, 1:] - r[:, :, :-1]).abs().mean() + (r[:, 1:] - r[:, :-1]).abs().mean()
    return total / scales


class _DepthLoss(nn.Module):
    def __init__(self, estimator: DepthEstimator, gradient_weight: float = 0.0) -> None:
        super().__init__()
        self.estimator = estimator
        self.gradient_weight = gradient_weight

    def forward(self, batch: dict) -> tuple[torch.Tensor, dict]:
        residual = self.estimator(batch["images"]) - batch["depth"].clamp_min(1e-3).log()
        error = residual.abs().mean()
        if not self.gradient_weight:
            return error, {"depth_l1_log": error.item()}
        gradient = gradient_matching_loss(residual)
        return error + self.gradient_weight * gradient, {"depth_l1_log": error.item(), "gradient": gradient.item()}


class DepthEstimatorJob:
    """Single frames -> a monocular metric depth estimator: L1 on log depth, plus
    ``gradient_weight`` x :func:`gradient_matching_loss` (sharper object edges)."""

    kind = "depth_estimator"

    def __init__(self, clips: Clips, config: DepthEstimatorConfig | None = None, gradient_weight: float = 0.0) -> None:
        self.settings = config or DepthEstimatorConfig()
        self.rgb = clips.rgb.reshape(-1, *clips.rgb.shape[2:])
        self.depth = clips.depth.reshape(-1, *clips.depth.shape[2:])
        self.estimator = self.settings.build()
        self.module = _DepthLoss(self.estimator, gradient_weight)

    def batch(self, generator: torch.Generator, batch_size: int, device: torch.device) -> dict:
        index = random_indices(generator, len(self.rgb), batch_size).numpy()
        images = to_model_images(self.rgb[index])
        depth = torch.from_numpy(self.depth[index].astype("float32"))
        if torch.rand((), generator=generator) < 0.5:  # horizontal flips keep z-depth valid
            images, depth = images.flip(-1), depth.flip(-1)
        return {"images": images.to(device), "depth": depth.to(device)}

    def config(self) -> dict:
        return {"widths": list(self.settings.widths)}

    def export(self, module: nn.Module) -> dict[str, torch.Tensor]:
        return module.estimator.state_dict()
