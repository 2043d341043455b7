"""Ray-casting renderer: exact depth on a known scene, moving parts equal to re-built static ones."""

import numpy as np
import pytest

from gem4d_lite.geometry.camera import intrinsics_from_fov, look_at
from gem4d_lite.geometry.se3 import make_pose, rotation_z
from gem4d_lite.world import assets, textures
from gem4d_lite.world.renderer import EpisodeRenderer, RenderPart


def _parts():
    rng = np.random.default_rng(0)
    block = assets.block_mesh()
    return [
        RenderPart("room", 0, assets.room_mesh(), (0.7, 0.7, 0.7)),
        RenderPart("table", 1, assets.table_mesh(), (0.7, 0.5, 0.3),
                   textures.make_blob_texture(assets.table_mesh(), rng, 0.013, density=0.05)),
        RenderPart("block", 2, block, (0.9, 0.1, 0.1), textures.make_blob_texture(block, rng, 0.008)),
    ]


def test_depth_of_the_table_plane_is_exact():
    K = intrinsics_from_fov(32, 32, 40.0)
    cam = look_at([0.0, 0.0, 0.5], [0.0, 0.0, 0.0], up=[0, 1, 0])  # straight down onto the table
    parts = _parts()[:2]
    poses = {p.name: np.eye(4)[None] for p in parts}
    frames = EpisodeRenderer(parts, poses, K, 32, 32).render(cam[None])
    # z-depth of a plane seen head-on is the same at every pixel
    assert np.allclose(frames.depth, 0.5, atol=2e-5)
    assert frames.depth[0, 16, 16] == pytest.approx(0.5, abs=1e-4)
    assert np.all(frames.instance == 1)


def test_moving_parts_render_like_static_scenes():
    """The per-part local casting (moving parts) must equal merging the part at that pose."""
    parts = _parts()
    F = 4
    block = np.stack([make_pose(rotation_z(0.3 * f), [0.03 * f, 0.02, 0.01 * f]) for f in range(F)])
    poses = {"room": np.repeat(np.eye(4)[None], F, 0), "table": np.repeat(np.eye(4)[None], F, 0), "block": block}
    K = intrinsics_from_fov(48, 48, 50.0)
    cams = np.stack([look_at([0.1 * f - 0.15, -0.5, 0.4], [0, 0, 0]) for f in range(F)])
    moving = EpisodeRenderer(parts, poses, K, 48, 48).render(cams)
    for f in range(F):
        single = EpisodeRenderer(parts, {n: p[f:f + 1] for n, p in poses.items()}, K, 48, 48).render(cams[f:f + 1])
        assert np.array_equal(single.instance[0], moving.instance[f])
        assert np.abs(single.depth[0] - moving.depth[f]).max() < 1e-5
        assert np.abs(single.rgb[0].astype(int) - moving.rgb[f]).max() <= 1
    assert (moving.instance == 2).sum() > 50  # the block is in view


def test_shading_and_texture_vary_within_an_object():
    parts = _parts()
    poses = {p.name: np.eye(4)[None] for p in parts}
    K = intrinsics_from_fov(64, 64, 30.0)
    frames = EpisodeRenderer(parts, poses, K, 64, 64).render(look_at([0.0, -0.25, 0.2], [0, 0, 0.02])[None])
    red = frames.rgb[0][frames.instance[0] == 2]
    assert len(red) > 100
    assert red[:, 0].mean() > 2 * red[:, 1].mean()  # it is a red block
    assert red[:, 0].std() > 10  # shaded faces and blobs, not a flat color


def test_bad_poses_are_refused():
    parts = _parts()
    poses = {p.name: np.eye(4)[None] for p in parts}
    poses["block"] = np.full((1, 4, 4), np.nan)
    with pytest.raises(ValueError, match="block"):
        EpisodeRenderer(parts, poses, intrinsics_from_fov(16, 16, 50.0), 16, 16)
    del poses["block"]
    with pytest.raises(ValueError, match="no poses"):
        EpisodeRenderer(parts, poses, intrinsics_from_fov(16, 16, 50.0), 16, 16)


def test_camera_outside_the_room_is_an_error():
    parts = _parts()[1:]  # no room: rays escape
    poses = {p.name: np.eye(4)[None] for p in parts}
    renderer = EpisodeRenderer(parts, poses, intrinsics_from_fov(16, 16, 50.0), 16, 16)
    with pytest.raises(RuntimeError, match="left the scene"):
        renderer.render(look_at([0, -0.5, 0.3], [0, 0, 0])[None])
