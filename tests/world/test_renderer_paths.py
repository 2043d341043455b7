"""The renderer's shortcuts give the same bits as the plain paths: room cast last, per-frame pixel rectangles."""

import numpy as np
import pytest

from gem4d_lite.geometry.camera import intrinsics_from_fov, look_at
from gem4d_lite.geometry.se3 import make_pose, rotation_z
from gem4d_lite.world import assets, textures
from gem4d_lite.world.renderer import EpisodeRenderer, RenderPart

F, SIZE = 4, 40


def _scene(block_offset: float = 0.0):
    rng = np.random.default_rng(1)
    block, table = assets.block_mesh(), assets.table_mesh()
    parts = [
        RenderPart("room", 0, assets.room_mesh(), (0.7, 0.7, 0.7), textures.make_blob_texture(assets.room_mesh(), rng, 0.05)),
        RenderPart("table", 1, table, (0.7, 0.5, 0.3), textures.make_blob_texture(table, rng, 0.013, density=0.05)),
        RenderPart("block", 2, block, (0.9, 0.1, 0.1), textures.make_blob_texture(block, rng, 0.008)),
        RenderPart("target", 3, assets.target_mesh(), (0.1, 0.2, 0.9)),
    ]
    eye = np.repeat(np.eye(4)[None], F, 0)
    poses = {"room": eye, "table": eye, "target": np.repeat(make_pose(rotation_z(0.2), [0.08, -0.05, 0.0])[None], F, 0),
             "block": np.stack([make_pose(rotation_z(0.4 * f), [0.04 * f + block_offset, 0.02, 0.015 * f])
                                for f in range(F)])}
    cams = np.stack([look_at([0.12 * f - 0.2, -0.45, 0.35], [0, 0, 0.02]) for f in range(F)])
    return EpisodeRenderer(parts, poses, intrinsics_from_fov(SIZE, SIZE, 55.0), SIZE, SIZE), cams


def test_the_room_is_found_as_the_enclosure_only_when_it_holds_everything():
    renderer, _ = _scene()
    assert renderer._enclosure == 0 and renderer.moving_parts == [2]
    outside, _ = _scene(block_offset=1.6)  # the block leaves the room at some frame
    assert outside._enclosure is None


def test_casting_the_room_last_changes_no_bit(monkeypatch):
    renderer, cams = _scene()
    last = renderer.render(cams)
    monkeypatch.setattr(renderer, "_cameras_inside_enclosure", lambda world_T_cam: False)  # room first, every ray
    first = renderer.render(cams)
    for name in ("rgb", "depth", "instance"):
        assert np.array_equal(getattr(last, name), getattr(first, name)), name
    assert (last.instance == 0).sum() > 0 and (last.instance == 2).sum() > 30  # room and block in view


def test_pixel_rectangles_hit_what_the_generic_cast_hits():
    renderer, cams = _scene()
    frames = renderer.render(cams)
    frame_index = np.repeat(np.arange(F), SIZE * SIZE)
    hits = renderer.cast(frame_index, np.tile(renderer._pixel_directions(), (F, 1)), cams)
    assert np.array_equal(hits.depth.astype(np.float32).reshape(F, SIZE, SIZE), frames.depth)
    assert np.array_equal(renderer._instance_ids[hits.part].reshape(F, SIZE, SIZE), frames.instance)


def test_a_scene_without_moving_parts_or_room_renders():
    renderer, cams = _scene()
    parts = [p for p in renderer.parts if p.name in ("room", "table")]
    still = EpisodeRenderer(parts, {p.name: np.repeat(np.eye(4)[None], F, 0) for p in parts}, renderer.K, SIZE, SIZE)
    assert still.moving_parts == [] and still._enclosure == 0
    assert set(np.unique(still.render(cams).instance)) <= {0, 1}
    no_room = EpisodeRenderer(parts[1:], {"table": np.repeat(np.eye(4)[None], F, 0)}, renderer.K, SIZE, SIZE)
    with pytest.raises(RuntimeError, match="left the scene"):
        no_room.render(cams)


def test_dot3_sums_as_einsum_does():
    """The renderer writes einsum's 3-term dot products out by coordinate; its bits rely on the same order."""
    from gem4d_lite.world.renderer import _dot3

    rng = np.random.default_rng(3)
    a, b, R = rng.normal(size=(50_000, 3)), rng.normal(size=(50_000, 3)), rng.normal(size=(50_000, 3, 3))
    assert _dot3(*a.T, *b.T).tobytes() == np.einsum("ni,ni->n", a, b).tobytes()
    rows = np.stack([_dot3(*R[:, i].T, *b.T) for i in range(3)], -1)
    assert rows.tobytes() == np.einsum("nij,nj->ni", R, b).tobytes()


def test_tint_rows_is_tint_by_channel():
    rng = np.random.default_rng(4)
    base, weight = rng.uniform(0, 1, (1000, 3)), rng.uniform(-1, 1, 1000)
    weight[:10] = 0.0
    expected = np.clip(np.where(weight[:, None] > 0, base + (1.0 - base) * weight[:, None],
                                base * (1.0 + weight[:, None])), 0.0, 1.0)
    assert textures.tint_rows(np.ascontiguousarray(base.T), weight).T.tobytes() == expected.tobytes()
    assert textures.tint(base, weight).tobytes() == expected.tobytes()


def test_cast_reports_misses_as_inf_and_no_part():
    renderer, cams = _scene()
    parts = [p for p in renderer.parts if p.name == "table"]
    table_only = EpisodeRenderer(parts, {"table": np.repeat(np.eye(4)[None], F, 0)}, renderer.K, SIZE, SIZE)
    dirs = np.tile(table_only._pixel_directions(), (F, 1))
    hits = table_only.cast(np.repeat(np.arange(F), SIZE * SIZE), dirs, cams)
    hit = hits.part >= 0
    assert hit.any() and (~hit).any()
    assert np.all(np.isinf(hits.depth[~hit])) and np.all(np.isfinite(hits.depth[hit]))
    assert np.all(hits.face[~hit] == -1)
