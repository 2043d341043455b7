"""The LK point tracker: subpixel accuracy on a known shift, TAP-Vid quality on world episodes
against the zero-motion floor, the forward-backward check on corrupted frames, bad input."""

from __future__ import annotations


import numpy as np
import pytest

from gem4d_lite.aids.config import TrackerConfig
from gem4d_lite.aids.point_tracker import PointTracks, track_points
from gem4d_lite.metrics.tracking import query_points_first, tapvid_metrics, zero_motion_tracks
from gem4d_lite.tiny_data import sample_path
from gem4d_lite.world.episode import load_episode


def blob_clip(shift_px: np.ndarray, num_frames: int = 9, size: int = 64, num_blobs: int = 200, seed: int = 0):
    """A texture of Gaussian blobs (sigma 1.5-3 px) translated by `shift_px` (2,) per frame.

    Rendered analytically at every pixel center, so the shift is exact to quantization.
    -> (F, size, size, 3) uint8.
    """
    rng = np.random.default_rng(seed)
    centers = rng.uniform(-10, size + 10, (num_blobs, 2))
    sigma = rng.uniform(1.5, 3.0, num_blobs)[:, None, None]
    amplitude = rng.uniform(-110, 110, num_blobs)[:, None, None]
    v, u = np.mgrid[0:size, 0:size].astype(float)
    frames = []
    for t in range(num_frames):
        cu, cv = (centers + shift_px * t).T
        d2 = (u - cu[:, None, None]) ** 2 + (v - cv[:, None, None]) ** 2
        frames.append(128 + np.sum(amplitude * np.exp(-d2 / (2 * sigma**2)), axis=0))
    gray = np.clip(np.round(np.stack(frames)), 0, 255).astype(np.uint8)
    return np.repeat(gray[..., None], 3, axis=-1)


def grid_queries(t: int = 0, lo: float = 12, hi: float = 51, n: int = 8) -> np.ndarray:
    g = np.linspace(lo, hi, n)
    uu, vv = np.meshgrid(g, g)
    return np.c_[np.full(n * n, t, float), uu.ravel(), vv.ravel()]


def first_mode(episode):
    queries, valid = query_points_first(episode.tracks, episode.visible)
    return queries[valid], episode.tracks[:, valid], episode.visible[:, valid]


@pytest.fixture(scope="module")
def samples():
    return {task: load_episode(sample_path(task)) for task in ("pick_up_block", "slide_block_to_target")}


# ---------------------------------------------------------------------------------------------
# accuracy


def test_recovers_a_known_subpixel_shift():
    shift = np.array([0.37, -0.23])  # pixels per frame
    frames = blob_clip(shift)
    queries = grid_queries()
    result = track_points(frames, queries)
    expected = queries[None, :, 1:] + shift * np.arange(9)[:, None, None]
    error = np.linalg.norm(result.tracks - expected, axis=-1)
    assert result.visible.mean() > 0.95
    assert error[result.visible].mean() < 0.1  # measured ~0.02 px
    assert np.quantile(error[result.visible], 0.95) < 0.2
    assert error[-1][result.visible[-1]].mean() < 0.2  # 8 chained steps (~3 px) do not drift


def test_tracks_backward_from_a_middle_query_frame():
    shift = np.array([-0.41, 0.29])
    frames = blob_clip(shift, seed=1)
    queries = grid_queries(t=4)
    result = track_points(frames, queries)
    expected = queries[None, :, 1:] + shift * (np.arange(9) - 4)[:, None, None]
    error = np.linalg.norm(result.tracks - expected, axis=-1)
    for t in (0, 8):  # four steps back and four forward
        assert result.visible[t].mean() > 0.9
        assert error[t][result.visible[t]].mean() < 0.2


def test_output_contract():
    frames = blob_clip(np.array([0.5, 0.0]), num_frames=5)
    queries = grid_queries(n=4)
    queries[::2, 0] = 2
    result = track_points(frames, queries)
    assert isinstance(result, PointTracks)
    assert result.tracks.shape == (5, 16, 2) and result.tracks.dtype == np.float32
    assert result.visible.shape == (5, 16) and result.visible.dtype == bool
    assert result.confidence.dtype == np.float32
    assert ((result.confidence >= 0) & (result.confidence <= 1)).all()
    assert (result.confidence[~result.visible] == 0).all()
    t = queries[:, 0].astype(int)
    np.testing.assert_allclose(result.tracks[t, np.arange(16)], queries[:, 1:], atol=1e-5)
    assert result.visible[t, np.arange(16)].all() and (result.confidence[t, np.arange(16)] == 1).all()
    empty = track_points(frames, np.zeros((0, 3)))
    assert empty.tracks.shape == (5, 0, 2) and empty.visible.shape == (5, 0)


# ---------------------------------------------------------------------------------------------
# world episodes: against the exact tracks


@pytest.mark.parametrize("task", ["pick_up_block", "slide_block_to_target"])
def test_beats_the_zero_motion_floor_on_world_episodes(samples, task):
    queries, gt, gt_visible = first_mode(samples[task])
    result = track_points(samples[task].rgb, queries)
    tracker = tapvid_metrics(queries, gt, gt_visible, result.tracks, result.visible, frame_size=(64, 64))
    floor = tapvid_metrics(queries, gt, gt_visible, zero_motion_tracks(queries, len(gt)),
                           np.ones_like(gt_visible), frame_size=(64, 64))
    # measured on the shipped samples: delta_avg 0.75 / 0.72 vs floor 0.37 / 0.40,
    # AJ 0.65 / 0.59 vs 0.23 / 0.26 (the arm moves up to ~25 px a frame: far from perfect)
    assert tracker["delta_avg"] > floor["delta_avg"] + 0.2
    assert tracker["average_jaccard"] > floor["average_jaccard"] + 0.2
    assert tracker["delta_avg"] < 0.95  # a sanity check that the prediction is not the ground truth


# ---------------------------------------------------------------------------------------------
# losses: the forward-backward check, and re-acquisition


@pytest.mark.parametrize("task", ["pick_up_block", "slide_block_to_target"])
def test_a_noise_frame_loses_points_and_they_come_back(samples, task):
    episode, k = samples[task], 4
    queries, _, _ = first_mode(episode)
    clean = track_points(episode.rgb, queries)
    frames = episode.rgb.copy()
    frames[k] = np.random.default_rng(0).integers(0, 256, frames[k].shape, dtype=np.uint8)
    noisy = track_points(frames, queries)
    tracked = clean.visible[k - 1] & (queries[:, 0] < k)
    assert tracked.sum() > 50
    # measured: 1-20 % pass the forward-backward check on noise; none is confident
    assert noisy.visible[k, tracked].mean() < 0.3
    assert noisy.reliable()[k, tracked].mean() < 0.05
    # re-acquired from the last reliable frame as soon as real frames return
    assert noisy.visible[k + 1, tracked].mean() > 0.8 * clean.visible[k + 1, tracked].mean()


def test_a_constant_frame_loses_every_point_without_crashing(samples):
    episode, k = samples["pick_up_block"], 6
    queries, _, _ = first_mode(episode)
    frames = episode.rgb.copy()
    frames[k] = 128
    result = track_points(frames, queries)
    earlier = queries[:, 0] < k
    assert not result.visible[k, earlier].any()  # a flat window cannot be tracked (min eigenvalue)
    assert (result.confidence[k, earlier] == 0).all()
    anchored = result.reliable()[k - 1, earlier]
    assert anchored.mean() > 0.5
    before = result.tracks[k - 1, earlier][anchored]
    held = result.tracks[k, earlier][anchored]
    np.testing.assert_array_equal(held, before)  # lost points hold their last reliable position
    assert result.visible[k + 1, earlier].mean() > 0.5


def test_a_point_leaving_the_image_is_lost():
    frames = blob_clip(np.array([1.5, 0.0]), seed=2)
    queries = np.array([[0, 58.0, 30.0], [0, 30.0, 30.0]])  # the first leaves at u > 63.5 by t = 4
    result = track_points(frames, queries)
    assert not result.visible[4:, 0].any()
    assert result.visible[:, 1].all()


# ---------------------------------------------------------------------------------------------
# input checks and speed


def test_bad_input_raises():
    frames = blob_clip(np.zeros(2), num_frames=3, num_blobs=30)
    queries = grid_queries(n=2)
    with pytest.raises(ValueError, match="shape"):
        track_points(frames[..., 0], queries)
    with pytest.raises(ValueError, match="uint8"):
        track_points(frames.astype(np.float32), queries)
    as_float = frames.astype(np.float32)
    as_float[1] = np.nan
    with pytest.raises(ValueError, match=r"frames \[1\] contain NaN"):
        track_points(as_float, queries)
    with pytest.raises(ValueError, match="queries must have shape"):
        track_points(frames, queries[:, :2])
    with pytest.raises(ValueError, match="not finite"):
        track_points(frames, np.array([[0, np.nan, 3.0]]))
    with pytest.raises(ValueError, match="query frames"):
        track_points(frames, np.array([[3, 10.0, 10.0]]))
    with pytest.raises(ValueError, match="integers"):
        track_points(frames, np.array([[0.5, 10.0, 10.0]]))
    with pytest.raises(ValueError, match="outside"):
        track_points(frames, np.array([[0, 64.0, 10.0]]))
    with pytest.raises(ValueError, match="window"):
        track_points(frames, queries, TrackerConfig(window=8))


