"""matplotlib strips (headless), stable track colors and per-frame point clouds."""

import io

import numpy as np
import pytest

from gem4d_lite.geometry.camera import project, transform_points
from gem4d_lite.viz.plots import depth_strip, frame_point_cloud, frame_strip, track_colors
from gem4d_lite.world.episode import WorldConfig, make_episode

F = 5


@pytest.fixture(scope="module")
def episode():
    return make_episode("reach_target", 0, WorldConfig(num_frames=F))


def test_track_colors_are_stable_and_distinct():
    colors = track_colors(256)
    assert colors.shape == (256, 3) and colors.dtype == np.uint8
    np.testing.assert_array_equal(track_colors(10), colors[:10])  # a track's color does not depend on P
    assert len(np.unique(colors, axis=0)) == 256
    nearest = np.sort(np.linalg.norm(colors[:8, None].astype(float) - colors[None, :8], axis=-1), 1)[:, 1]
    assert nearest.min() > 40  # neighbouring track indices get clearly different colors


def test_frame_point_cloud_drops_the_room_and_reprojects_onto_its_pixels(episode):
    f = 2
    points, rgb = frame_point_cloud(episode, f)
    room = episode.instance_names.index("room")
    keep = episode.instance[f] != room
    assert len(points) == len(rgb) == keep.sum() < keep.size
    uv, z = project(transform_points(np.linalg.inv(episode.world_T_cam[f]), points), episode.K)
    rows, cols = np.nonzero(keep)
    np.testing.assert_allclose(uv, np.column_stack([cols, rows]), atol=1e-6)
    np.testing.assert_allclose(z, episode.depth[f][keep], rtol=1e-6)
    np.testing.assert_array_equal(rgb, episode.rgb[f][keep])
    with pytest.raises(IndexError, match="out of range"):
        frame_point_cloud(episode, F)


def test_frame_strip_draws_every_frame_and_its_visible_tracks(episode):
    fig = frame_strip(episode)
    assert len(fig.axes) == F
    for f, ax in enumerate(fig.axes):
        np.testing.assert_array_equal(ax.images[0].get_array(), episode.rgb[f])
        (scatter,) = ax.collections
        offsets = scatter.get_offsets()
        assert len(offsets) == episode.visible[f].sum()
        np.testing.assert_allclose(offsets, episode.tracks[f, episode.visible[f]])
    assert all(not ax.collections for ax in frame_strip(episode, tracks=False).axes)
    png = io.BytesIO()
    fig.savefig(png, format="png")  # renders headless, with no pyplot backend involved
    assert png.getvalue().startswith(b"\x89PNG") and len(png.getvalue()) > 10_000


def test_depth_strip_shares_one_color_scale_in_meters(episode):
    fig = depth_strip(episode)
    frame_axes = [ax for ax in fig.axes if ax.images]
    assert len(frame_axes) == F
    limits = {ax.images[0].get_clim() for ax in frame_axes}
    not_room = episode.instance != episode.instance_names.index("room")
    assert limits == {(float(episode.depth[not_room].min()), float(episode.depth[not_room].max()))}
    assert limits.pop()[1] < episode.depth.max()  # the far walls do not stretch the scale
    colorbar = [ax for ax in fig.axes if not ax.images]
    assert len(colorbar) == 1 and colorbar[0].get_ylabel() == "depth (m)"
