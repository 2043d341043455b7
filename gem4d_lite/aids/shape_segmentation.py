"""Block or target disk? Tell same-colored objects apart by the shape that explains their silhouette.

`segmentation.object_mask` splits a color's pixels by their height above the table (a disk is
4 mm high, a block 5 cm). On estimated depth that split fails: the estimator flattens blocks to
0.3-5 cm and lifts disks to 0.3-3 cm (validation episodes), so blocks vanish and disks become
blocks. Here each connected component of the color is fitted with both known shapes
(`aids.shape_fit`, depth-free) and takes the kind whose silhouette fits better; the object is the
largest component of the asked kind plus the components of that kind whose fitted center lies
within `merge_radius` of it (an object cut in two by the gripper). A component that neither shape
explains (mismatch above `ShapeConfig.max_component_mismatch`: e.g. a block touching a disk of
its color) falls back to the height split of `object_mask` for its pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.aids.config import SegmentationConfig, ShapeConfig
from gem4d_lite.aids.segmentation import color_mask, components, object_mask
from gem4d_lite.aids.shape_fit import ShapeFit, fit_shape

SHAPE_OF = {"block": "block", "target": "disk"}


@dataclass
class ShapeMask:
    """The object's mask (H, W) bool and the shape fit of its largest component (None if none / not trusted)."""

    mask: np.ndarray
    fit: ShapeFit | None


def classify_component(component: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray, config: ShapeConfig,
                       ignore: np.ndarray | None = None) -> tuple[str, ShapeFit]:
    """("block" | "target" | "unknown", the better fit) of one component mask (H, W) bool."""
    block = fit_shape("block", component, K, world_T_cam, config, ignore)
    disk = fit_shape("disk", component, K, world_T_cam, config, ignore)
    best, kind = (block, "block") if block.mismatch <= disk.mismatch else (disk, "target")
    return (kind if best.mismatch <= config.max_component_mismatch else "unknown"), best


def shape_object_mask(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray, color: str,
                      kind: str, seg: SegmentationConfig = SegmentationConfig(), config: ShapeConfig = ShapeConfig(),
                      ignore: np.ndarray | None = None) -> ShapeMask:
    """Mask of the `color` block or target (kind "block" / "target") by shape; rgb (H, W, 3) uint8, depth (H, W) m.

    Depth is used only for the pixels of components no shape explains (the height split) and to
    drop pixels without valid depth (as `object_mask` does). ignore (H, W): occluder pixels (the EE).
    """
    depth = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    colored = color_mask(rgb, color, seg) & valid
    count, labels, sizes = components(colored)
    chosen = []  # (size, fit, component) of the asked kind
    unknown = np.zeros_like(colored)
    for label in range(1, count):
        if sizes[label] < seg.min_pixels:
            continue
        component = labels == label
        label_kind, fit = classify_component(component, K, world_T_cam, config, ignore)
        if label_kind == kind:
            chosen.append((int(sizes[label]), fit, component))
        elif label_kind == "unknown":
            unknown |= component
    mask = np.zeros_like(colored)
    fit = None
    if chosen:
        chosen.sort(key=lambda c: -c[0])
        fit = chosen[0][1]
        for _, other, component in chosen:
            if np.linalg.norm(other.center - fit.center) <= seg.merge_radius:
                mask |= component
    if unknown.any():  # the height split, restricted to the pixels no shape explains
        split = object_mask(rgb, np.where(unknown, depth, 0.0), K, world_T_cam, color, kind, seg)
        if split.sum() > mask.sum():
            mask, fit = split, None
    return ShapeMask(mask, fit)
