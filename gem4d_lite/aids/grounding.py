"""3D scene grounding (paper section 3.3, first step of AIDS): instruction + frame -> object point clouds.

The paper asks Qwen-VL which objects the instruction names and SAM 2 for their masks, then
lifts the masks with depth. The lite version parses the instruction (`aids.instruction`),
segments by color (`aids.segmentation`) and lifts the masks with `lift_mask`.

Design of the result: `ground_scene` never raises because something is not in view. Each
`GroundedObject` carries `found` and a human-readable `reason` ("no red block in view",
"no end effector found", "depth is non-finite or missing over all 23 pixels of the red block"),
so a caller can fall back, re-ground a later frame or report.
A caller that cannot go on without everything calls `grounding.require()`, which raises
`GroundingError` listing every reason. Bad input (wrong shapes, unparseable instruction)
raises ValueError as everywhere else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.aids.config import SegmentationConfig, ShapeConfig
from gem4d_lite.aids.instruction import ParsedInstruction, parse_instruction
from gem4d_lite.aids.segmentation import bin_color_mask, color_mask, ee_mask, object_mask
from gem4d_lite.aids.shape_fit import ShapeFit
from gem4d_lite.aids.shape_segmentation import shape_object_mask
from gem4d_lite.geometry.camera import transform_points, unproject


class GroundingError(RuntimeError):
    """Raised by `Grounding.require()` when an object the task needs was not found; `reasons` lists why."""

    def __init__(self, reasons: list[str]):
        self.reasons = list(reasons)
        super().__init__("grounding failed: " + "; ".join(self.reasons))


@dataclass
class GroundedObject:
    """One grounded object: its mask, its lifted world points and whether it counts as found."""

    role: str  # "target" (acted on), "ee" (end effector) or "place" (where the target goes)
    name: str  # the world's name ("red_block", "blue_target", "bin") or "end effector"
    mask: np.ndarray  # (H, W) bool
    points: np.ndarray  # (M, 3) world meters, the mask pixels with valid depth
    found: bool
    reason: str = ""  # why it is not found ("" when found)
    color: str | None = None  # what it looks like, for `appearance_mask` (None for the bin)
    kind: str = ""  # "block", "target", "bin" or "ee"
    depthless: int = 0  # pixels that look like it but have non-finite or non-positive depth
    shape: ShapeFit | None = None  # the known shape fitted to the mask (blocks and disks, when enabled)

    @property
    def centroid(self) -> np.ndarray | None:
        """(3,) mean of the points in meters, None when there are none."""
        return self.points.mean(axis=0) if len(self.points) else None


@dataclass
class Grounding:
    """Everything the first AIDS step finds in one frame."""

    instruction: ParsedInstruction
    target: GroundedObject
    ee: GroundedObject
    place: GroundedObject | None  # None for tasks without a place (reach, pick up)

    def objects(self) -> list[GroundedObject]:
        return [o for o in (self.target, self.ee, self.place) if o is not None]

    @property
    def ok(self) -> bool:
        """True when every object the task needs was found."""
        return all(o.found for o in self.objects())

    @property
    def reasons(self) -> list[str]:
        """Why objects were not found (empty when `ok`)."""
        return [o.reason for o in self.objects() if not o.found]

    def require(self) -> "Grounding":
        """This grounding, or GroundingError listing what is missing."""
        if not self.ok:
            raise GroundingError(self.reasons)
        return self


def lift_mask(mask: np.ndarray, depth: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray) -> np.ndarray:
    """World points (M, 3) of the mask pixels: back-project with z-depth (meters) and move by world_T_cam (4, 4).

    mask (H, W) bool, depth (H, W). Pixels with non-finite or non-positive depth are skipped;
    points come in row-major pixel order.
    """
    mask, depth = np.asarray(mask, dtype=bool), np.asarray(depth, dtype=np.float64)
    if mask.ndim != 2 or mask.shape != depth.shape:
        raise ValueError(f"mask {mask.shape} and depth {depth.shape} must both be (H, W)")
    world_T_cam = np.asarray(world_T_cam, dtype=np.float64)
    if world_T_cam.shape != (4, 4):
        raise ValueError(f"world_T_cam must be (4, 4), got {world_T_cam.shape}")
    keep = mask & np.isfinite(depth) & (depth > 0)
    rows, cols = np.nonzero(keep)
    uv = np.stack([cols, rows], -1).astype(np.float64)
    points_cam = unproject(uv, depth[rows, cols], np.asarray(K, dtype=np.float64))
    return transform_points(world_T_cam, points_cam).reshape(-1, 3)


def appearance_mask(rgb: np.ndarray, color: str | None, kind: str,
                    config: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """(H, W) bool: the pixels that look like the object (its color), whatever their depth says."""
    if kind == "ee":
        return ee_mask(rgb, config)
    if kind == "bin":
        return bin_color_mask(rgb, config)
    return color_mask(rgb, color, config)


def _no_valid_depth(depth: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth, dtype=np.float64)
    return ~(np.isfinite(depth) & (depth > 0))


def _grounded(role: str, name: str, label: str, mask: np.ndarray, depth, K, world_T_cam,
              config: SegmentationConfig, looks: np.ndarray, color: str | None, kind: str) -> GroundedObject:
    points = lift_mask(mask, depth, K, world_T_cam)
    depthless = int((looks & _no_valid_depth(depth)).sum())
    if not mask.any() and depthless >= config.min_pixels:
        reason = f"depth is non-finite or missing over all {depthless} pixels of the {label}"
    elif not mask.any():
        reason = f"no {label} in view" if role != "ee" else "no end effector found"
    elif len(points) < config.min_pixels:
        reason = f"only {len(points)} pixels of the {label} with valid depth (< min_pixels {config.min_pixels})"
    else:
        reason = ""
    return GroundedObject(role, name, mask, points, found=reason == "", reason=reason, color=color, kind=kind,
                          depthless=depthless)


def ground_scene(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray,
                 instruction: str | ParsedInstruction,
                 config: SegmentationConfig = SegmentationConfig(), shape: ShapeConfig | None = None) -> Grounding:
    """Ground the instruction's objects and the end effector in one frame.

    rgb (H, W, 3) uint8, depth (H, W) meters, K (3, 3), world_T_cam (4, 4); `instruction` is
    text (parsed with `parse_instruction`, ValueError if it cannot be) or a ParsedInstruction.
    Missing objects are reported in the result, not raised (see the module docstring).
    With `shape` (enabled), blocks and target disks are told apart by their fitted shapes
    (`aids.shape_segmentation`), not by their height in the depth, and keep the fit.
    """
    parsed = instruction if isinstance(instruction, ParsedInstruction) else parse_instruction(instruction)
    ee_looks = ee_mask(rgb, config)

    def ground_object(role: str, color: str | None, kind: str, name: str) -> GroundedObject:
        fit = None
        if shape is not None and shape.enabled and kind in ("block", "target"):
            found = shape_object_mask(rgb, depth, K, world_T_cam, color, kind, config, shape, ignore=ee_looks)
            mask, fit = found.mask, found.fit
        else:
            mask = object_mask(rgb, depth, K, world_T_cam, color, kind, config)
        label = name.replace("_", " ")
        looks = appearance_mask(rgb, color, kind, config)
        grounded = _grounded(role, name, label, mask, depth, K, world_T_cam, config, looks, color, kind)
        grounded.shape = fit
        return grounded

    target = ground_object("target", parsed.color, parsed.object_kind, parsed.object_name)
    ee = _grounded("ee", "end effector", "end effector", ee_looks, depth, K, world_T_cam, config, ee_looks,
                   "gripper", "ee")
    place = None
    if parsed.place_kind is not None:
        place = ground_object("place", parsed.place_color, parsed.place_kind, parsed.place_name)
    return Grounding(parsed, target, ee, place)
