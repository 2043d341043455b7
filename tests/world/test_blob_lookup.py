"""The blob textures' grid lookup returns cKDTree's nearest blob bit for bit (distance and index).

`BlobTexture.albedo` no longer asks the KD-tree about every surface point but a grid of per-cell
candidate lists (`textures._BlobGrid`); rendering stays pinned only if the grid's (dist, idx) are
exactly the tree's. Checked on random points inside and outside the grid, on surface points,
near-ties, duplicate centers, and the points a real render looks up.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from gem4d_lite.world import assets, textures


def _grid_query(texture: textures.BlobTexture, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grid's answer, whatever the size thresholds of `BlobTexture.nearest`."""
    return textures._BlobGrid(texture._tree).nearest(points)


def _assert_same(texture: textures.BlobTexture, points: np.ndarray, grid: textures._BlobGrid | None = None) -> None:
    d0, i0 = texture._tree.query(points, k=1)
    d1, i1 = (grid or textures._BlobGrid(texture._tree)).nearest(points)
    assert d1.dtype == d0.dtype and i1.dtype == i0.dtype
    np.testing.assert_array_equal(i1, i0)
    assert d1.tobytes() == d0.tobytes()  # bit for bit, not merely close


def test_tree_distance_is_left_to_right_sum_of_squares():
    """The premise of the grid: cKDTree's k=1 distance is sqrt((dx*dx + dy*dy) + dz*dz), in that order."""
    rng = np.random.default_rng(0)
    centers = rng.uniform(-1, 1, (400, 3))
    points = rng.uniform(-1.5, 1.5, (1_000_000, 3))
    dist, idx = cKDTree(centers).query(points, k=1)
    d = points - centers[idx]
    assert np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]).tobytes() == dist.tobytes()


MESHES = {
    "block": (assets.block_mesh, 0.008, 0.07),
    "target": (assets.target_mesh, 0.009, 0.07),
    "cup": (assets.cup_mesh, 0.008, 0.07),
    "bin": (assets.bin_mesh, 0.01, 0.07),
    "table": (assets.table_mesh, 0.013, 0.035),
    "table_dense": (assets.table_mesh, 0.006, 0.22),
    "room": (assets.room_mesh, 0.05, 0.05),
}


@pytest.mark.parametrize("name", sorted(MESHES))
def test_grid_matches_tree_on_textures(name):
    make_mesh, radius, density = MESHES[name]
    mesh = make_mesh()
    rng = np.random.default_rng(len(name))
    texture = textures.make_blob_texture(mesh, rng, radius, density=density)
    lo, hi = mesh.bounds
    span = hi - lo
    surface, _ = trimesh.sample.sample_surface(mesh, 60_000, seed=1)
    points = np.concatenate([
        np.asarray(surface),  # where renders look
        np.asarray(surface) + rng.normal(scale=1e-6, size=surface.shape),  # float32-depth-like noise
        rng.uniform(lo - 0.6 * span, hi + 0.6 * span, (60_000, 3)),  # inside and outside the grid
        rng.uniform(lo, hi, (20_000, 3)),  # inside the bounds: hollow interiors, far from every blob
        [[1e6, -1e6, 3.0], [0.0, 0.0, 0.0]],
    ])
    grid = textures._BlobGrid(texture._tree)
    _assert_same(texture, points, grid)
    _assert_same(texture, points[::-1].copy(), grid)  # the cells built by the first call answer again
    f = np.floor((points - grid.origin) * grid.inv_h)
    assert np.any(np.all((f >= 0) & (f < grid.shape_f), axis=1))
    assert np.any(~np.all((f >= 0) & (f < grid.shape_f), axis=1))  # both branches exercised


def test_grid_matches_tree_on_ties_and_duplicates():
    """Equidistant centers and repeated centers: the tree's choice, since near-ties go to the tree."""
    rng = np.random.default_rng(3)
    centers = rng.uniform(0, 1, (200, 3))
    centers = np.concatenate([centers, centers[:20]])  # exact duplicates
    centers = np.concatenate([centers, np.round(rng.uniform(0, 1, (100, 3)), 1)])  # on a lattice: many ties
    texture = textures.BlobTexture(centers, np.ones(len(centers)), 0.05)
    a, b = centers[rng.integers(0, len(centers), 20_000)], centers[rng.integers(0, len(centers), 20_000)]
    lattice = np.round(rng.uniform(-0.2, 1.2, (20_000, 3)), 2)
    points = np.concatenate([0.5 * (a + b), centers, lattice, rng.uniform(0, 1, (20_000, 3))])
    _assert_same(texture, points)


@pytest.mark.parametrize("count", [1, 2, 3, 17])
def test_grid_matches_tree_on_few_blobs(count):
    rng = np.random.default_rng(count)
    centers = rng.uniform(-0.02, 0.02, (count, 3))
    texture = textures.BlobTexture(centers, rng.uniform(-1, 1, count), 0.01)
    _assert_same(texture, rng.uniform(-0.05, 0.05, (5_000, 3)))


def test_albedo_unchanged_and_thresholds():
    """albedo through the grid equals the tree-based formula it replaced, below and above the size thresholds."""
    mesh = assets.table_mesh()
    rng = np.random.default_rng(7)
    texture = textures.make_blob_texture(mesh, rng, 0.013, density=0.035)
    base = np.array(assets.FIXED_COLORS["table"])
    tree = cKDTree(texture.centers)
    for n in (10, 600, 5_000, 40_000):
        points = np.asarray(trimesh.sample.sample_surface(mesh, n, seed=n)[0])
        dist, idx = tree.query(points, k=1)
        weight = (np.exp(-0.5 * (dist / texture.radius) ** 2) * texture.amplitudes[idx])[:, None]
        expected = np.clip(np.where(weight > 0, base + (1.0 - base) * weight, base * (1.0 + weight)), 0.0, 1.0)
        assert texture.albedo(points, base).tobytes() == expected.tobytes()
    assert texture._grid is not None  # the grid was built and used


def test_grid_matches_tree_on_render_points():
    """The local points a 64x64 render of the bench episode looks up, part by part."""
    from gem4d_lite.bench.rendering import bench_renderer

    renderer, world_T_cam = bench_renderer(64)
    asked: dict[str, list[np.ndarray]] = {}
    for part in renderer.parts:
        if part.texture is not None:
            def record(points, _texture=part.texture, _name=part.name):
                asked.setdefault(_name, []).append(np.array(points))
                return textures.BlobTexture.nearest(_texture, points)
            part.texture.nearest = record
    try:
        renderer.render(world_T_cam)
    finally:
        for part in renderer.parts:
            if part.texture is not None:
                del part.texture.nearest
    assert sum(len(p) for v in asked.values() for p in v) == 9 * 64 * 64
    for part in renderer.parts:
        if part.name in asked:
            _assert_same(part.texture, np.concatenate(asked[part.name]))


def test_every_blob_candidate_path_matches_tree():
    """Few blobs x few points: `_nearest_among` (no grid), on ties too, and through `BlobTexture.nearest`."""
    rng = np.random.default_rng(11)
    lattice = np.round(rng.uniform(0, 0.05, (12, 3)), 2)
    for centers in (rng.uniform(-0.03, 0.03, (16, 3)), np.concatenate([lattice, lattice[:3]])):
        texture = textures.BlobTexture(centers, rng.uniform(-1, 1, len(centers)), 0.01)
        points = np.concatenate([rng.uniform(-0.06, 0.06, (2_500, 3)), np.round(rng.uniform(0, 0.05, (1_000, 3)), 2),
                                 0.5 * (centers[rng.integers(0, len(centers), 500)]
                                        + centers[rng.integers(0, len(centers), 500)])])
        assert len(points) * len(centers) <= textures.BRUTE_PAIRS
        d0, i0 = texture._tree.query(points, k=1)
        for d1, i1 in (textures._nearest_among(texture._tree, points), texture.nearest(points)):
            np.testing.assert_array_equal(i1, i0)
            assert d1.tobytes() == d0.tobytes()
        assert texture._grid is None
