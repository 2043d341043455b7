"""Color segmentation with OpenCV: the SAM 2 stand-in of AIDS grounding.

The toy world paints every object one flat color, then shades it (ambient + diffuse) and
textures it with darker / lighter blobs. Shading and darkening scale R, G and B together and
lightening mixes toward white, so the HUE of a surface survives both while its saturation and
value vary. The rules below therefore test the hue tightly and saturation / value loosely
(OpenCV HSV: H in [0, 180), S and V in [0, 255]):

- `color_mask`: |H - H_color| <= hue_tolerance (circular), S >= min_saturation, V >= min_value.
  The hue table is computed from `world.assets` (PALETTE, and FIXED_COLORS["gripper"] for the
  magenta gripper). The table is brown (H = 16) and yellow is H = 25, so hue_tolerance must
  stay below ~8.
- `object_mask`: a block and a flat target disk can share a color; pixels are lifted to the
  world with depth and the camera pose, and a target keeps the pixels at most
  `flat_max_height` above the table, a block the pixels above it. The bin (dark warm gray,
  nearly unsaturated) has its own low-saturation rule.
- the chosen region is the largest connected component plus the fragments near it (an object
  cut in two by an occluder), see `largest_component` / `_merge_nearby_3d`.
- `prompted_mask`: the components of a color that contain, or lie within `prompt_radius_px`
  of, seed points (the SAM 2 point-prompt stand-in, used while keypoints propagate the mask).

Every function returns an (H, W) bool mask, possibly empty: callers decide what "not found"
means (`min_pixels` is the threshold the grounding uses).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from gem4d_lite.aids.config import SegmentationConfig
from gem4d_lite.geometry.camera import depth_to_points
from gem4d_lite.world.assets import FIXED_COLORS, PALETTE

# Named colors the segmenter knows (RGB in [0, 1]). "gripper" and "magenta" are the EE's color.
NAMED_COLORS: dict[str, tuple[float, float, float]] = {
    **PALETTE, "gripper": FIXED_COLORS["gripper"], "magenta": FIXED_COLORS["gripper"]}
OBJECT_KINDS = ("block", "target", "bin")


def _rgb_to_hsv_pixel(rgb01: tuple[float, float, float]) -> np.ndarray:
    pixel = np.round(np.asarray(rgb01) * 255).astype(np.uint8).reshape(1, 1, 3)
    return cv2.cvtColor(pixel, cv2.COLOR_RGB2HSV)[0, 0].astype(int)


REFERENCE_HUES: dict[str, int] = {name: int(_rgb_to_hsv_pixel(rgb)[0]) for name, rgb in NAMED_COLORS.items()}
BIN_HUE: int = int(_rgb_to_hsv_pixel(FIXED_COLORS["bin"])[0])


def _check_rgb(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be uint8, got {rgb.dtype}")
    return rgb


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W, 3) int16 OpenCV HSV."""
    return cv2.cvtColor(np.ascontiguousarray(_check_rgb(rgb)), cv2.COLOR_RGB2HSV).astype(np.int16)


def hue_distance(hue: np.ndarray, reference: int) -> np.ndarray:
    """Circular distance between OpenCV hues (period 180)."""
    d = np.abs(np.asarray(hue, dtype=np.int16) - reference) % 180
    return np.minimum(d, 180 - d)


def color_mask(rgb: np.ndarray, color: str, config: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """(H, W) bool: pixels of the named color ("red", "green", "blue", "yellow", "gripper").

    rgb: (H, W, 3) uint8. Raises ValueError for an unknown color name.
    """
    if color not in REFERENCE_HUES:
        raise ValueError(f"unknown color {color!r}; known colors: {', '.join(REFERENCE_HUES)}")
    hsv = to_hsv(rgb)
    return ((hue_distance(hsv[..., 0], REFERENCE_HUES[color]) <= config.hue_tolerance)
            & (hsv[..., 1] >= config.min_saturation) & (hsv[..., 2] >= config.min_value))


def bin_color_mask(rgb: np.ndarray, config: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """(H, W) bool: dark warm-gray pixels (the bin): hue near the bin's, low but non-zero saturation.

    The arm and the room are cool grays (H ~ 110), the cup is almost white (S < 8) and the
    table is saturated (S > 45), which leaves the bin.
    """
    hsv = to_hsv(rgb)
    return ((hue_distance(hsv[..., 0], BIN_HUE) <= config.bin_hue_tolerance)
            & (hsv[..., 1] >= config.bin_min_saturation) & (hsv[..., 1] <= config.bin_max_saturation)
            & (hsv[..., 2] <= config.bin_max_value))


# ----------------------------------------------------------------------------- components


def components(mask: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """8-connected components of a bool mask: (count including background 0, labels (H, W), sizes (count,))."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    return count, labels, stats[:, cv2.CC_STAT_AREA]


def largest_component(mask: np.ndarray, merge_px: int = 0) -> np.ndarray:
    """The largest connected component of `mask`, plus every component within `merge_px` pixels of it."""
    count, labels, sizes = components(mask)
    if count <= 1:
        return np.zeros_like(mask, dtype=bool)
    best = labels == (1 + int(np.argmax(sizes[1:])))
    if merge_px <= 0 or count == 2:
        return best
    kernel = np.ones((2 * merge_px + 1, 2 * merge_px + 1), np.uint8)
    near = cv2.dilate(best.astype(np.uint8), kernel).astype(bool)
    touching = np.unique(labels[near & mask])
    return np.isin(labels, touching[touching > 0])


def _merge_nearby_3d(mask: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """Largest component of `mask` plus the components whose 3D centroid is within `radius` of its centroid.

    points: (H, W, 3) world point map. An object cut in two by an occluder (a disk under a block,
    a block behind a finger) is far apart in pixels but not in the world.
    """
    count, labels, sizes = components(mask)
    if count <= 1:
        return np.zeros_like(mask, dtype=bool)
    best = 1 + int(np.argmax(sizes[1:]))
    flat_labels, flat_points = labels.reshape(-1), points.reshape(-1, 3)
    sums = np.zeros((count, 3))
    np.add.at(sums, flat_labels, flat_points)
    centroids = sums / np.maximum(sizes, 1)[:, None]
    keep = np.linalg.norm(centroids - centroids[best], axis=1) <= radius
    keep[0] = False
    keep[best] = True
    return keep[labels]


# ----------------------------------------------------------------------------- objects


def footprint_distance(xy: np.ndarray, footprint_xy: np.ndarray) -> np.ndarray:
    """(N,) signed xy distance (meters, negative inside) of points xy (N, 2) to the convex hull of footprint_xy (P, 2).

    Outside a corner this is a lower bound of the true distance (the largest facet distance),
    which is all the margin test needs. Fewer than 3 or collinear footprint points: the distance
    to the nearest footprint point.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    footprint_xy = np.asarray(footprint_xy, dtype=np.float64).reshape(-1, 2)
    if len(footprint_xy) >= 3:
        try:
            hull = ConvexHull(footprint_xy)
            return (xy @ hull.equations[:, :2].T + hull.equations[:, 2]).max(axis=1)
        except QhullError:
            pass
    if len(footprint_xy) == 0:
        return np.full(len(xy), np.inf)
    return np.linalg.norm(xy[:, None] - footprint_xy[None], axis=-1).min(axis=1)


def object_mask(rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, world_T_cam: np.ndarray, color: str | None,
                kind: str, config: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """(H, W) bool mask of one object: a `color` block / target, or the bin (`color` ignored).

    rgb (H, W, 3) uint8; depth (H, W) z-depth in meters; K (3, 3); world_T_cam (4, 4).
    Heights come from the depth lifted to the world (table top at z = 0). Color pixels higher
    than `config.flat_max_height` are block pixels; lower ones are target pixels, except those
    whose xy lies inside a block's footprint (+ `footprint_margin`): the bottom rows of a
    block's side faces. The result is the largest component plus the fragments whose 3D
    centroid lies within `config.merge_radius` of it.
    """
    if kind not in OBJECT_KINDS:
        raise ValueError(f"unknown object kind {kind!r}; known kinds: {', '.join(OBJECT_KINDS)}")
    rgb = _check_rgb(rgb)
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"depth {depth.shape} and rgb {rgb.shape} must have the same height and width")
    valid = np.isfinite(depth) & (depth > 0)
    points = depth_to_points(np.where(valid, depth, 0.0), K, world_T_cam)
    if kind == "bin":
        return _merge_nearby_3d(bin_color_mask(rgb, config) & valid, points, config.merge_radius)
    if color is None:
        raise ValueError(f"a {kind} needs a color")
    colored = color_mask(rgb, color, config) & valid
    high = colored & (points[..., 2] > config.flat_max_height)
    low = colored & ~high
    if kind == "block":
        block = _merge_nearby_3d(high, points, config.merge_radius)
        if block.any() and low.any():
            rows, cols = np.nonzero(low)
            inside = footprint_distance(points[rows, cols, :2], points[block][:, :2]) <= config.footprint_margin
            block[rows[inside], cols[inside]] = True
        return block
    if high.any() and low.any():  # target: drop the bottom rows of same-colored blocks
        count, labels, _ = components(high)
        rows, cols = np.nonzero(low)
        for label in range(1, count):
            footprint = points[labels == label][:, :2]
            inside = footprint_distance(points[rows, cols, :2], footprint) <= config.footprint_margin
            low[rows[inside], cols[inside]] = False
    return _merge_nearby_3d(low, points, config.merge_radius)


def ee_mask(rgb: np.ndarray, config: SegmentationConfig = SegmentationConfig()) -> np.ndarray:
    """(H, W) bool mask of the end effector: the largest magenta component (+ fragments within `ee_merge_px`)."""
    return largest_component(color_mask(rgb, "gripper", config), config.ee_merge_px)


def prompted_mask(rgb: np.ndarray, seed_pixels: np.ndarray, config: SegmentationConfig = SegmentationConfig(),
                  color: str = "gripper") -> np.ndarray:
    """(H, W) bool: the components of `color` that contain or lie within `prompt_radius_px` of a seed point.

    seed_pixels: (N, 2) pixel coordinates (u, v) = (column, row); seeds outside the image are
    ignored. No seeds (N = 0) gives an empty mask.
    """
    mask = color_mask(rgb, color, config)
    seeds = np.asarray(seed_pixels, dtype=np.float64).reshape(-1, 2)
    seeds = seeds[np.all(np.isfinite(seeds), axis=1)]
    if len(seeds) == 0 or not mask.any():
        return np.zeros_like(mask)
    _, labels, _ = components(mask)
    vv, uu = np.nonzero(mask)
    # a component is prompted when one of its pixels lies within prompt_radius_px of a seed
    d2 = (uu[:, None] - seeds[None, :, 0]) ** 2 + (vv[:, None] - seeds[None, :, 1]) ** 2
    hit = d2.min(axis=1) <= config.prompt_radius_px**2
    chosen = np.unique(labels[vv[hit], uu[hit]])
    return np.isin(labels, chosen[chosen > 0])
