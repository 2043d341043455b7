"""The renderable parts of one episode: room, table, layout objects and arm links.

Instance ids: 0 room, 1 table, 2 arm, 3 gripper, then the layout objects in order. Object
textures (and the table's and room's) are drawn from the episode's generator; the arm's
textures are the same in every episode, since it is the same robot.
"""

from __future__ import annotations

import numpy as np

from gem4d_lite.world import assets, textures
from gem4d_lite.world.arm import GRIPPER_LINKS, ToyArm
from gem4d_lite.world.renderer import RenderPart
from gem4d_lite.world.scene import Layout

FIXED_INSTANCES = ("room", "table", "arm", "gripper")
BLOB_RADIUS = {"room": 0.05, "table": 0.013, "block": 0.008, "target": 0.009, "cup": 0.008, "bin": 0.01,
               "arm": 0.01}
_MESH_OF_KIND = {"block": assets.block_mesh, "target": assets.target_mesh, "cup": assets.cup_mesh,
                 "bin": assets.bin_mesh}
_ARM_PARTS: dict[int, list[RenderPart]] = {}


def object_color(kind: str, color: str) -> tuple[float, float, float]:
    return assets.PALETTE[color] if kind in ("block", "target") else assets.FIXED_COLORS[kind]


def arm_parts(arm: ToyArm) -> list[RenderPart]:
    """One part per arm link, textured identically in every episode (cached per arm)."""
    if id(arm) not in _ARM_PARTS:
        rng = np.random.default_rng(12345)
        parts = []
        for link, mesh in arm.link_meshes.items():
            kind = "gripper" if link in GRIPPER_LINKS else "arm"
            texture = textures.make_blob_texture(mesh, rng, BLOB_RADIUS["arm"], density=0.05, contrast=0.6)
            parts.append(RenderPart(f"link/{link}", FIXED_INSTANCES.index(kind), mesh, assets.FIXED_COLORS[kind],
                                    texture))
        _ARM_PARTS[id(arm)] = parts
    return _ARM_PARTS[id(arm)]


def episode_parts(layout: Layout, arm: ToyArm, rng: np.random.Generator) -> tuple[list[RenderPart], list[str]]:
    """All parts of an episode and the instance names indexed by instance id."""
    room, table = assets.room_mesh(), assets.table_mesh()
    parts = [
        RenderPart("room", 0, room, assets.FIXED_COLORS["room"],
                   textures.make_blob_texture(room, rng, BLOB_RADIUS["room"], density=0.05, contrast=0.35)),
        RenderPart("table", 1, table, assets.FIXED_COLORS["table"],
                   textures.make_blob_texture(table, rng, BLOB_RADIUS["table"], density=0.035, contrast=0.7)),
    ]
    names = list(FIXED_INSTANCES)
    for obj in layout.objects:
        mesh = _MESH_OF_KIND[obj.kind]()
        texture = textures.make_blob_texture(mesh, rng, BLOB_RADIUS[obj.kind], density=0.07)
        parts.append(RenderPart(obj.name, len(names), mesh, object_color(obj.kind, obj.color), texture))
        names.append(obj.name)
    return parts + arm_parts(arm), names
