"""Objects of the toy tabletop world: meshes in their own frame and colors (their textures: world.textures).

Every object's frame has its origin at the center of its bottom face, z up, so an object
resting on the table has a pose with z = 0. Textures are fixed to the object (blobs placed
in object coordinates, world.textures).
"""

from __future__ import annotations

import numpy as np
import trimesh

# Colors an instruction may name (RGB in [0, 1]); hues far apart for OpenCV segmentation.
PALETTE: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.16, 0.14),
    "green": (0.18, 0.70, 0.25),
    "blue": (0.16, 0.32, 0.88),
    "yellow": (0.92, 0.80, 0.15),
}
FIXED_COLORS: dict[str, tuple[float, float, float]] = {
    "room": (0.72, 0.75, 0.80),
    "table": (0.74, 0.58, 0.40),
    "cup": (0.95, 0.95, 0.93),
    "bin": (0.35, 0.33, 0.31),
    "arm": (0.62, 0.64, 0.68),
    "gripper": (0.85, 0.15, 0.75),
}

BLOCK_SIZE = 0.05
TARGET_RADIUS = 0.045
TARGET_HEIGHT = 0.004
CUP_RADIUS, CUP_HEIGHT = 0.03, 0.07
BIN_INNER, BIN_HEIGHT, BIN_WALL = 0.13, 0.055, 0.008
TABLE_EXTENT = (1.4, 1.2)
ROOM_EXTENT = (3.0, 3.0, 2.4)


def block_mesh(size: float = BLOCK_SIZE) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=(size, size, size))
    mesh.apply_translation((0, 0, size / 2))
    return mesh


def target_mesh(radius: float = TARGET_RADIUS, height: float = TARGET_HEIGHT) -> trimesh.Trimesh:
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=24)
    mesh.apply_translation((0, 0, height / 2))
    return mesh


def cup_mesh(radius: float = CUP_RADIUS, height: float = CUP_HEIGHT) -> trimesh.Trimesh:
    wall = trimesh.creation.annulus(r_min=radius - 0.005, r_max=radius, height=height, sections=20)
    wall.apply_translation((0, 0, height / 2))
    bottom = trimesh.creation.cylinder(radius=radius, height=0.006, sections=20)
    bottom.apply_translation((0, 0, 0.003))
    return trimesh.util.concatenate([wall, bottom])


def bin_mesh(inner: float = BIN_INNER, height: float = BIN_HEIGHT, wall: float = BIN_WALL) -> trimesh.Trimesh:
    outer = inner + 2 * wall
    parts = [trimesh.creation.box(extents=(outer, outer, wall), transform=_translation(0, 0, wall / 2))]
    offset = (inner + wall) / 2
    for x, y, ex, ey in [(offset, 0, wall, outer), (-offset, 0, wall, outer), (0, offset, inner, wall),
                         (0, -offset, inner, wall)]:
        parts.append(trimesh.creation.box(extents=(ex, ey, height), transform=_translation(x, y, height / 2)))
    return trimesh.util.concatenate(parts)


def table_mesh(extent: tuple[float, float] = TABLE_EXTENT, thickness: float = 0.04) -> trimesh.Trimesh:
    """Table top: its top face at z = 0 (this object's frame is the world frame)."""
    return trimesh.creation.box(extents=(extent[0], extent[1], thickness), transform=_translation(0, 0, -thickness / 2))


def room_mesh(extent: tuple[float, float, float] = ROOM_EXTENT) -> trimesh.Trimesh:
    """A closed box around the scene (faces pointing inward) so that every camera ray hits something."""
    box = trimesh.creation.box(extents=extent, transform=_translation(0, 0, extent[2] / 2 - 0.8))
    box.invert()
    return box


def _translation(x: float, y: float, z: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


def support_height(kind: str) -> float:
    """Height of the surface an object offers to a block put on it (bin: its floor)."""
    return BIN_WALL if kind == "bin" else 0.0
