"""The frozen geometry teacher G (paper Eq. 5; the PAGE-4D / VGGT stand-in, docs/design.md §2).

A tiny cross-frame transformer over a whole RGB clip, built like VGGT at toy scale:

- every frame is cut into ``patch`` x ``patch`` pixel patches (a strided conv), plus frozen
  sin-cos (t, y, x) positions and a learned embedding that marks the reference frame 0;
- blocks ALTERNATE between frame-wise attention (tokens attend within their frame) and global
  attention (all tokens of the clip attend to each other), VGGT's "alternating attention";
- three heads read the final tokens: per-pixel depth (log-meters, a linear map from each
  token to its patch of pixels), a per-pixel moving-object logit, and per frame the camera
  pose relative to frame 0 (``cam0_T_cam``: a 6-D rotation + translation, from the frame's
  mean token).

``g_0`` (the distillation target) = the tokens after block ``feature_layer`` of the frames
the world model generates; with ``patch = 16`` the grid is 4 x 4 tokens per 64 x 64 frame, the
video DiT's grid. Training it on all tasks gives the ``dynamic`` teacher (knows what moves);
on static twins only (only the camera moves) the ``static`` one.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from gem4d_lite.models.dit import sincos_space_time_embedding


class TransformerBlock(nn.Module):
    """Pre-LayerNorm transformer block (multi-head self-attention + 4x GELU MLP)."""

    def __init__(self, hidden: int, heads: int) -> None:
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden {hidden} must be divisible by heads {heads}")
        self.heads = heads
        self.norm1 = nn.LayerNorm(hidden)
        self.qkv = nn.Linear(hidden, 3 * hidden)
        self.proj = nn.Linear(hidden, hidden)
        self.norm2 = nn.LayerNorm(hidden)
        self.mlp = nn.Sequential(nn.Linear(hidden, 4 * hidden), nn.GELU(), nn.Linear(4 * hidden, hidden))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, N, D) -> (B, N, D), attention over the N axis."""
        b, n, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        attended = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(b, n, d)
        x = x + self.proj(attended)
        return x + self.mlp(self.norm2(x))


def rotation_from_6d(six: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) rotation by Gram-Schmidt on two 3-vectors (Zhou et al. 2019)."""
    a, b = six[..., :3], six[..., 3:]
    x = F.normalize(a, dim=-1)
    y = F.normalize(b - (x * b).sum(-1, keepdim=True) * x, dim=-1)
    z = torch.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


class GeometryTeacher(nn.Module):
    """Clip (B, F, 3, H, W) in [-1, 1] -> depth, motion logits, relative camera poses, tokens.

    Args:
        image_size: H = W in pixels; num_frames: F; patch: pixel patch size;
        hidden, depth, heads: transformer size (blocks alternate frame / global attention);
        feature_layer: which block's output is g_0 (1-indexed; default the last).
    """

    def __init__(self, image_size: int = 64, num_frames: int = 9, patch: int = 16, hidden: int = 128,
                 depth: int = 4, heads: int = 4, feature_layer: int | None = None) -> None:
        super().__init__()
        if image_size % patch:
            raise ValueError(f"image_size {image_size} must be divisible by patch {patch}")
        self.image_size, self.num_frames, self.patch, self.hidden = image_size, num_frames, patch, hidden
        self.grid = image_size // patch
        self.feature_layer = depth if feature_layer is None else feature_layer
        if not 1 <= self.feature_layer <= depth:
            raise ValueError(f"feature_layer must lie in [1, {depth}], got {feature_layer}")
        self.patch_embed = nn.Conv2d(3, hidden, patch, stride=patch)
        self.register_buffer("pos_embed", sincos_space_time_embedding(num_frames, self.grid, self.grid, hidden)[None],
                             persistent=False)
        self.reference_embed = nn.Parameter(torch.zeros(hidden))
        self.blocks = nn.ModuleList(TransformerBlock(hidden, heads) for _ in range(depth))
        self.norm = nn.LayerNorm(hidden)
        self.depth_head = nn.Linear(hidden, patch * patch)
        self.motion_head = nn.Linear(hidden, patch * patch)
        self.pose_head = nn.Sequential(nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, 9))
        nn.init.normal_(self.reference_embed, std=0.02)

    def _tokens(self, rgb: torch.Tensor, stop_at: int | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(final tokens (B, F, n, D), tokens after block ``stop_at`` or None)."""
        expected = (self.num_frames, 3, self.image_size, self.image_size)
        if rgb.ndim != 5 or tuple(rgb.shape[1:]) != expected:
            raise ValueError(f"rgb must have shape (B, {expected}), got {tuple(rgb.shape)}")
        b, f = rgb.shape[:2]
        n = self.grid * self.grid
        x = self.patch_embed(rgb.flatten(0, 1)).flatten(2).transpose(1, 2)  # (B*F, n, D)
        x = x.reshape(b, f * n, self.hidden) + self.pos_embed
        x = x.view(b, f, n, self.hidden)
        x = torch.cat([x[:, :1] + self.reference_embed, x[:, 1:]], dim=1)
        kept = None
        for index, block in enumerate(self.blocks, start=1):
            if index % 2:  # frame-wise attention
                x = block(x.reshape(b * f, n, self.hidden)).view(b, f, n, self.hidden)
            else:  # global attention over the whole clip
                x = block(x.reshape(b, f * n, self.hidden)).view(b, f, n, self.hidden)
            if index == stop_at:
                kept = x
        return x, kept

    def features(self, rgb: torch.Tensor) -> torch.Tensor:
        """g_0 of a clip: tokens after ``feature_layer``, (B, F, grid * grid, hidden)."""
        _, kept = self._tokens(rgb, stop_at=self.feature_layer)
        return kept

    def _unpatch(self, values: torch.Tensor) -> torch.Tensor:
        """(B, F, n, p*p) -> (B, F, H, W)."""
        b, f = values.shape[:2]
        g, p = self.grid, self.patch
        return values.view(b, f, g, g, p, p).permute(0, 1, 2, 4, 3, 5).reshape(b, f, g * p, g * p)

    def forward(self, rgb: torch.Tensor) -> dict[str, torch.Tensor]:
        """rgb (B, F, 3, H, W) -> {"depth" (B, F, H, W) meters, "log_depth", "motion_logits" (B, F, H, W),
        "cam0_T_cam" (B, F, 4, 4)}."""
        x, _ = self._tokens(rgb)
        x = self.norm(x)
        log_depth = self._unpatch(self.depth_head(x))
        pose = self.pose_head(x.mean(dim=2))  # (B, F, 9)
        b, f = pose.shape[:2]
        cam0_T_cam = torch.eye(4, dtype=x.dtype, device=x.device).repeat(b, f, 1, 1)
        cam0_T_cam[..., :3, :3] = rotation_from_6d(pose[..., :6])
        cam0_T_cam[..., :3, 3] = pose[..., 6:]
        return {"log_depth": log_depth, "depth": log_depth.exp(),
                "motion_logits": self._unpatch(self.motion_head(x)), "cam0_T_cam": cam0_T_cam}


def teacher_loss(prediction: dict[str, torch.Tensor], depth: torch.Tensor, moving: torch.Tensor,
                 cam0_T_cam: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
    """L1 on log depth + BCE on the motion mask + (L1 translation [m] + Frobenius rotation) on poses.

    depth (B, F, H, W) meters; moving (B, F, H, W) bool; cam0_T_cam (B, F, 4, 4).
    """
    depth_loss = (prediction["log_depth"] - depth.clamp_min(1e-3).log()).abs().mean()
    motion_loss = F.binary_cross_entropy_with_logits(prediction["motion_logits"], moving.float())
    rotation_loss = (prediction["cam0_T_cam"][..., :3, :3] - cam0_T_cam[..., :3, :3]).square().sum((-1, -2)).mean()
    translation_loss = (prediction["cam0_T_cam"][..., :3, 3] - cam0_T_cam[..., :3, 3]).abs().sum(-1).mean()
    loss = depth_loss + motion_loss + 10.0 * (rotation_loss + translation_loss)
    return loss, {"depth_l1_log": depth_loss.item(), "motion_bce": motion_loss.item(),
                  "rotation": rotation_loss.item(), "translation_m": translation_loss.item()}


@dataclass
class TeacherConfig:
    """Architecture of :class:`GeometryTeacher` (``flavor``: "dynamic" or "static", for the record)."""

    flavor: str = "dynamic"
    image_size: int = 64
    num_frames: int = 9
    patch: int = 16
    hidden: int = 128
    depth: int = 4
    heads: int = 4
    feature_layer: int = 4

    def build(self) -> GeometryTeacher:
        return GeometryTeacher(image_size=self.image_size, num_frames=self.num_frames, patch=self.patch,
                               hidden=self.hidden, depth=self.depth, heads=self.heads,
                               feature_layer=self.feature_layer)
