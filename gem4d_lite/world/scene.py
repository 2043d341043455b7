"""Scene layouts: which objects stand where on the table at the start of an episode.

Objects are named `<color>_<kind>` ("red_block", "blue_target") except the unique `cup`
and `bin`. Layout sampling is rejection sampling of footprints (discs) inside the
workspace rectangle, seeded by the caller's numpy Generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gem4d_lite.geometry.se3 import make_pose, rotation_z
from gem4d_lite.world import assets

# Workspace on the table (world meters) where objects are placed: reachable and in view.
WORKSPACE_X = (-0.19, 0.19)
WORKSPACE_Y = (-0.11, 0.15)

FOOTPRINT_RADIUS = {
    "block": assets.BLOCK_SIZE * 0.72,
    "target": assets.TARGET_RADIUS,
    "cup": assets.CUP_RADIUS,
    "bin": (assets.BIN_INNER + 2 * assets.BIN_WALL) * 0.72,
}


@dataclass
class SceneObject:
    """An object of the layout with its initial pose world_T_object (4, 4)."""

    name: str
    kind: str  # block | target | cup | bin
    color: str  # a PALETTE name, or the fixed color's key for cup / bin
    pose: np.ndarray

    @property
    def xy(self) -> np.ndarray:
        return self.pose[:2, 3]


@dataclass
class Layout:
    objects: list[SceneObject]

    def by_name(self, name: str) -> SceneObject:
        for obj in self.objects:
            if obj.name == name:
                return obj
        raise KeyError(f"no object named {name!r} in the layout (have {[o.name for o in self.objects]})")

    def of_kind(self, kind: str) -> list[SceneObject]:
        return [o for o in self.objects if o.kind == kind]


class LayoutSampler:
    """Places objects one by one with a minimum clearance between footprints."""

    def __init__(self, rng: np.random.Generator, clearance: float = 0.03):
        self.rng = rng
        self.clearance = clearance
        self.objects: list[SceneObject] = []

    def _free(self, xy: np.ndarray, radius: float) -> bool:
        for obj in self.objects:
            if np.linalg.norm(obj.xy - xy) < radius + FOOTPRINT_RADIUS[obj.kind] + self.clearance:
                return False
        return True

    def place(self, kind: str, color: str, name: str | None = None, tries: int = 200,
              region: tuple[tuple[float, float], tuple[float, float]] | None = None) -> SceneObject:
        """Sample a free position (and a yaw) for one object; raises RuntimeError when the table is full."""
        radius = FOOTPRINT_RADIUS[kind]
        (x0, x1), (y0, y1) = region or (WORKSPACE_X, WORKSPACE_Y)
        for _ in range(tries):
            xy = np.array([self.rng.uniform(x0 + radius, x1 - radius), self.rng.uniform(y0 + radius, y1 - radius)])
            if self._free(xy, radius):
                yaw = self.rng.uniform(-np.pi / 4, np.pi / 4) if kind in ("block", "bin") else 0.0
                obj = SceneObject(name or f"{color}_{kind}", kind, color, make_pose(rotation_z(yaw), [*xy, 0.0]))
                self.objects.append(obj)
                return obj
        raise RuntimeError(f"could not place a {kind} after {tries} tries")

    def layout(self) -> Layout:
        return Layout(list(self.objects))
