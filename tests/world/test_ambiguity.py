"""Lesson 1 of the paper, rendered: configurations with (near-)identical frames but different geometry or tracks."""

import numpy as np
import pytest

from gem4d_lite.world.ambiguity import (
    aperture_pair,
    correspondence_error,
    pixel_loss,
    scale_ambiguity_pair,
    textureless_slide_pair,
)


def rgb_abs_diff(pair) -> np.ndarray:
    return np.abs(pair.rgb_a.astype(np.int16) - pair.rgb_b.astype(np.int16))


@pytest.fixture(scope="module")
def scale2():
    return scale_ambiguity_pair(scale=2.0, num_frames=4, seed=0)


def test_scale_pair_power_of_two_renders_bit_identical_frames(scale2):
    # scaling by 2 commutes exactly with float32 ray casting: not one intensity level differs
    assert scale2.rgb_a.shape == (4, 64, 64, 3)
    assert rgb_abs_diff(scale2).max() == 0
    assert scale2.pixel_loss() == 0.0


@pytest.mark.parametrize("scale", [0.5, 1.7, 3.0])
def test_scale_pair_other_scales_differ_by_at_most_one_level_on_few_pixels(scale):
    pair = scale_ambiguity_pair(scale=scale, num_frames=4, seed=1)
    diff = rgb_abs_diff(pair)
    assert diff.max() <= 1
    assert (diff > 0).any(-1).mean() < 1e-3  # measured: at most 3 of 16384 pixels (scale 3)
    np.testing.assert_allclose(pair.depth_b / pair.depth_a, scale, rtol=1e-4)


def test_scale_pair_depths_scale_tracks_agree_world_points_differ(scale2):
    np.testing.assert_allclose(scale2.depth_b / scale2.depth_a, 2.0, rtol=1e-4)
    np.testing.assert_allclose(scale2.tracks_b, scale2.tracks_a, atol=1e-4)
    assert correspondence_error(scale2.tracks_a, scale2.tracks_b, scale2.visible) < 1e-4
    # visibility uses an absolute 3 mm depth tolerance, so it is not exactly scale-invariant: a few
    # grazing points flip (4 of 384 here)
    assert (scale2.visible_a != scale2.visible_b).mean() < 0.02
    np.testing.assert_allclose(scale2.points_b, 2.0 * scale2.points_a, atol=1e-9)
    assert np.abs(scale2.points_b - scale2.points_a).max() > 0.2  # meters: a different scene
    # the camera and the sliding block move twice as far in B (Eq. 1's T and dX scale with D)
    np.testing.assert_allclose(scale2.world_T_cam_b[:, :3, 3], 2.0 * scale2.world_T_cam_a[:, :3, 3])
    blue = scale2.track_owner == "blue_block"
    travel_a = np.linalg.norm(scale2.points_a[-1, blue] - scale2.points_a[0, blue], axis=-1)
    travel_b = np.linalg.norm(scale2.points_b[-1, blue] - scale2.points_b[0, blue], axis=-1)
    assert travel_a.min() > 0.05
    np.testing.assert_allclose(travel_b, 2.0 * travel_a)
    assert scale2.visible.mean() > 0.3


@pytest.fixture(scope="module")
def slide():
    return textureless_slide_pair(shift=0.05, num_frames=4, seed=0)


def test_textureless_slide_identical_frames_but_tracks_far_apart(slide):
    assert slide.pixel_loss() == 0.0
    assert rgb_abs_diff(slide).max() == 0
    np.testing.assert_array_equal(slide.depth_a, slide.depth_b)
    belt = slide.track_owner == "belt"
    assert slide.visible[:, belt].sum() > 40
    assert slide.correspondence_error("belt") > 5.0  # measured 7.8 px (16 px at the last frame)
    last = slide.visible[-1] & belt
    assert correspondence_error(slide.tracks_a[-1], slide.tracks_b[-1], last) > 10.0
    assert slide.correspondence_error("table") == 0.0  # the static table agrees: only the belt differs
    # B's belt points really move (in the world), A's do not
    travel = slide.points_b[-1, belt] - slide.points_b[0, belt]
    np.testing.assert_allclose(travel, [[0.15, 0, 0]] * belt.sum(), atol=1e-12)
    np.testing.assert_array_equal(slide.points_a[-1, belt], slide.points_a[0, belt])


def test_textureless_slide_also_hidden_from_a_moving_camera():
    pair = textureless_slide_pair(shift=0.05, num_frames=4, seed=2, moving_camera=True)
    assert pair.pixel_loss() == 0.0
    assert pair.correspondence_error("belt") > 5.0


def test_textured_control_makes_the_same_slide_visible(slide):
    control = textureless_slide_pair(shift=0.05, num_frames=4, seed=0, textured=True)
    assert control.pixel_loss() > 1e-3  # measured 7.0e-3
    assert (rgb_abs_diff(control).max(-1) > 10).mean() > 0.05
    np.testing.assert_allclose(control.tracks_b, slide.tracks_b)  # the same motion as the textureless pair


def test_aperture_pair_hides_the_motion_along_the_stripes():
    pair = aperture_pair(shift=0.05, stripe_angle_deg=30.0, num_frames=4)
    assert pair.pixel_loss() == 0.0
    assert pair.correspondence_error() > 3.0  # measured 5.7 px
    gap = np.linalg.norm(pair.points_b[1] - pair.points_a[1], axis=-1)
    np.testing.assert_allclose(gap, 0.05 * np.cos(np.radians(30.0)), atol=1e-12)
    control = aperture_pair(shift=0.05, stripe_angle_deg=30.0, num_frames=4, stripes=False)
    assert control.pixel_loss() > 1e-3  # blobs instead of stripes: the same motions are visible
    np.testing.assert_allclose(control.tracks_b, pair.tracks_b)


def test_pixel_loss_units():
    a = np.zeros((2, 4, 4, 3), dtype=np.uint8)
    b = np.full_like(a, 255)
    assert pixel_loss(a, b) == 1.0
    b[...] = 51
    assert pixel_loss(a, b) == pytest.approx(0.04)
    with pytest.raises(ValueError, match="one shape"):
        pixel_loss(a, b[:1])


def test_correspondence_error_masks_and_rejects_empty():
    a = np.zeros((2, 3, 2))
    b = a.copy()
    b[:, 0] = [3.0, 4.0]  # 5 px off
    b[:, 1] = [30.0, 40.0]  # 50 px off, but hidden below
    visible = np.array([[True, False, True], [True, False, True]])
    assert correspondence_error(a, b, visible) == pytest.approx(2.5)
    with pytest.raises(ValueError, match="no track entry"):
        correspondence_error(a, b, np.zeros((2, 3), dtype=bool))
    with pytest.raises(ValueError, match="visible must have shape"):
        correspondence_error(a, b, visible[0])


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="scale"):
        scale_ambiguity_pair(scale=0.0)
    with pytest.raises(ValueError, match="num_frames"):
        scale_ambiguity_pair(num_frames=1)
    with pytest.raises(ValueError, match="belt's end"):
        textureless_slide_pair(shift=0.5, num_frames=4)


def test_same_seed_same_pair():
    a, b = textureless_slide_pair(seed=3), textureless_slide_pair(seed=3)
    np.testing.assert_array_equal(a.rgb_b, b.rgb_b)
    np.testing.assert_array_equal(a.tracks_b, b.tracks_b)


def test_eq1_with_each_configurations_geometry_gives_its_own_tracks(slide):
    belt = slide.track_owner == "belt"
    for which, other in (("a", "b"), ("b", "a")):
        for f in range(slide.tracks_a.shape[0] - 1):
            predicted = slide.eq1_tracks(which, f)
            np.testing.assert_allclose(predicted, getattr(slide, f"tracks_{which}")[f + 1], atol=1e-3)
            assert np.linalg.norm(predicted - getattr(slide, f"tracks_{other}")[f + 1], axis=-1)[belt].mean() > 3.0
    with pytest.raises(ValueError, match="which"):
        slide.eq1_tracks("c", 0)
