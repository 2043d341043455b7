"""TAP-Vid metrics: hand-made cases with known answers, and the reference formula on random data."""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.metrics.tracking import (
    THRESHOLDS_PX,
    evaluation_mask,
    mean_over_videos,
    query_points_first,
    tapvid_metrics,
    tapvid_metrics_batch,
    zero_motion_tracks,
)

RATE_KEYS = ["delta_avg", "occlusion_accuracy", "average_jaccard"] + [
    f"{name}_{t}" for name in ("pts_within", "jaccard") for t in THRESHOLDS_PX
]


def random_video(rng: np.random.Generator, F: int = 10, N: int = 30, size=(64, 64)):
    """Ground truth with occlusions; every track visible at least once. -> queries, tracks, visible."""
    W, H = size
    tracks = np.cumsum(rng.normal(0, 1.5, (F, N, 2)), axis=0) + rng.uniform(8, [W - 8, H - 8], (1, N, 2))
    visible = rng.random((F, N)) > 0.3
    visible[rng.integers(0, F, N), np.arange(N)] = True
    queries, valid = query_points_first(tracks, visible)
    assert valid.all()
    return queries, tracks, visible


def metric(queries, gt, gt_vis, pred, pred_vis, size=(256, 256), mode="first"):
    return tapvid_metrics(queries, gt, gt_vis, pred, pred_vis, frame_size=size, query_mode=mode)


# ---------------------------------------------------------------------------------------------
# known answers


def test_perfect_prediction_scores_one_everywhere():
    q, gt, vis = random_video(np.random.default_rng(0))
    m = metric(q, gt, vis, gt.copy(), vis.copy(), size=(64, 64))
    for key in RATE_KEYS:
        assert m[key] == 1.0, key


def test_constant_offset_of_3px_at_256_scale():
    q, gt, vis = random_video(np.random.default_rng(1), size=(256, 256))
    m = metric(q, gt, vis, gt + np.array([3.0, 0.0]), vis, size=(256, 256))
    assert [m[f"pts_within_{t}"] for t in THRESHOLDS_PX] == [0.0, 0.0, 1.0, 1.0, 1.0]
    assert m["delta_avg"] == pytest.approx(0.6)
    assert m["average_jaccard"] == pytest.approx(0.6)  # all predicted visible where gt is: J = within
    assert m["occlusion_accuracy"] == 1.0


def test_threshold_is_strict_as_in_the_reference():
    q, gt, vis = random_video(np.random.default_rng(2), size=(256, 256))
    m = metric(q, gt, vis, gt + np.array([0.0, 4.0]), vis)  # exactly 4 px: not "within 4"
    assert m["pts_within_4"] == 0.0 and m["pts_within_8"] == 1.0


def test_frame_size_rescaling_counts_64px_errors_four_times_bigger():
    q, gt, vis = random_video(np.random.default_rng(3))
    pred = gt + np.array([1.5, 0.0])  # 1.5 px in the clip's own pixels
    at_256 = metric(q, gt, vis, pred, vis, size=(256, 256))  # 1.5 px: within 2, 4, 8, 16
    at_64 = metric(q, gt, vis, pred, vis, size=(64, 64))  # 6 px at 256: within 8, 16
    assert at_256["delta_avg"] == pytest.approx(0.8)
    assert at_64["delta_avg"] == pytest.approx(0.4)
    # per axis: a 64 x 128 clip scales u by 4 and v by 2
    assert metric(q, gt, vis, gt + [0.0, 1.5], vis, size=(64, 128))["delta_avg"] == pytest.approx(0.6)


def test_predictions_where_gt_is_invisible_do_not_count_for_delta():
    q, gt, vis = random_video(np.random.default_rng(4))
    pred = np.where(vis[..., None], gt, gt + 50.0)  # wild wherever the point is hidden
    m = metric(q, gt, vis, pred, vis, size=(64, 64))
    assert m["delta_avg"] == 1.0 and m["average_jaccard"] == 1.0  # predicted invisible there: no FP


def test_query_frame_and_earlier_frames_are_not_evaluated_in_first_mode():
    q, gt, vis = random_video(np.random.default_rng(5))
    t = q[:, 0].astype(int)
    F, N = vis.shape
    not_after = np.arange(F)[:, None] <= t[None, :]
    pred = np.where(not_after[..., None], gt + 30.0, gt)
    pred_vis = np.where(not_after, ~vis, vis)
    m = metric(q, gt, vis, pred, pred_vis, size=(64, 64))
    for key in RATE_KEYS:
        assert m[key] == 1.0, key
    assert m["num_evaluated"] == int((np.arange(F)[:, None] > t[None, :]).sum())
    # "strided" scores the frames before the query too (there gt is hidden, so only the flipped
    # visibility shows), but still not the query frame itself
    strided = metric(q, gt, vis, pred, pred_vis, size=(64, 64), mode="strided")
    before = (np.arange(F)[:, None] < t[None, :]).sum()
    assert before > 0
    assert strided["occlusion_accuracy"] == pytest.approx(1 - before / (F * N - N))
    only_query_wrong = np.where((np.arange(F)[:, None] == t[None, :])[..., None], gt + 30.0, gt)
    assert metric(q, gt, vis, only_query_wrong, vis, mode="strided")["delta_avg"] == 1.0


def test_small_case_computed_by_hand():
    """Two points, five frames, 256 x 256 (no rescaling). Errors along u only.

    point A: queried at t=0, evaluated at 1..4; gt visible [T T T F T], predicted [T T T T F],
             errors at 1, 2, 4: 0.5, 3, 10 (frame 3 is hidden: a false positive at any threshold)
    point B: queried at t=1, evaluated at 2..4; gt visible [F T T T F], predicted [T T T T F],
             errors at 2, 3: 0, 20 (frame 0 is wrong and predicted visible but not evaluated)
    Evaluated pairs: 7; occlusion agreements A1 A2 B2 B3 B4 = 5 -> OA 5/7.
    gt-visible evaluated: A1 A2 A4 B2 B3 = 5; within thr 1, 2, 4, 8, 16: 2, 2, 3, 3, 4 ->
    delta = 14 / 25. Jaccard: thr 1, 2: TP 2, FP 3 (A2, A3, B3) -> 2/8; thr 4, 8, 16: TP 3
    (A4 predicted hidden), FP 2 (A3, B3) -> 3/7. AJ = (2/8 + 2/8 + 3 * 3/7) / 5.
    """
    F = 5
    gt = np.zeros((F, 2, 2))
    gt[:, :, 0] = np.arange(F)[:, None] * 2.0 + 100.0
    gt[:, :, 1] = [50.0, 150.0]
    gt_vis = np.array([[1, 1, 1, 0, 1], [0, 1, 1, 1, 0]], bool).T
    pred_vis = np.array([[1, 1, 1, 1, 0], [1, 1, 1, 1, 0]], bool).T
    error_u = np.array([[0, 0.5, 3, 0, 10], [40, 0, 0, 20, 0]], float).T
    pred = gt.copy()
    pred[:, :, 0] += error_u
    queries = np.array([[0, *gt[0, 0]], [1, *gt[1, 1]]])
    m = metric(queries, gt, gt_vis, pred, pred_vis)
    assert m["num_evaluated"] == 7 and m["num_gt_visible"] == 5
    assert m["occlusion_accuracy"] == pytest.approx(5 / 7)
    assert [m[f"pts_within_{t}"] for t in THRESHOLDS_PX] == pytest.approx([0.4, 0.4, 0.6, 0.6, 0.8])
    assert m["delta_avg"] == pytest.approx(14 / 25)
    assert [m[f"jaccard_{t}"] for t in THRESHOLDS_PX] == pytest.approx([2 / 8, 2 / 8, 3 / 7, 3 / 7, 3 / 7])
    assert m["average_jaccard"] == pytest.approx((2 / 8 + 2 / 8 + 9 / 7) / 5)


def test_all_visible_prediction_occlusion_accuracy_is_the_visible_share():
    q, gt, vis = random_video(np.random.default_rng(6))
    evaluated = evaluation_mask(q[:, 0].astype(int), vis.shape[0])
    m = metric(q, gt, vis, gt, np.ones_like(vis))
    assert m["occlusion_accuracy"] == pytest.approx(vis[evaluated].mean())
    assert m["average_jaccard"] == pytest.approx(vis[evaluated].sum() / evaluated.sum())


# ---------------------------------------------------------------------------------------------
# queries, floor, batch, degenerate input


def test_query_points_first_uses_the_first_visible_frame():
    gt = np.arange(4 * 3 * 2, dtype=float).reshape(4, 3, 2)
    vis = np.array([[0, 1, 0], [1, 1, 0], [1, 0, 0], [0, 1, 0]], bool)
    queries, valid = query_points_first(gt, vis)
    assert valid.tolist() == [True, True, False]
    np.testing.assert_array_equal(queries[0], [1, *gt[1, 0]])
    np.testing.assert_array_equal(queries[1], [0, *gt[0, 1]])
    assert np.isnan(queries[2]).all()
    with pytest.raises(ValueError, match="not finite"):
        metric(queries, gt, vis, gt, vis)  # never-visible tracks must be dropped first


def test_zero_motion_floor_holds_the_query_pixel():
    q, gt, vis = random_video(np.random.default_rng(7))
    floor = zero_motion_tracks(q, vis.shape[0])
    assert floor.shape == gt.shape and floor.dtype == np.float32
    np.testing.assert_allclose(floor[3], q[:, 1:], rtol=1e-6)
    # a static scene: the floor is perfect
    static = np.repeat(gt[:1], gt.shape[0], axis=0)
    vis0 = np.ones_like(vis)
    q0, _ = query_points_first(static, vis0)
    assert metric(q0, static, vis0, zero_motion_tracks(q0, vis.shape[0]), vis0)["delta_avg"] == 1.0


def test_no_evaluable_point_gives_nan_and_the_batch_mean_skips_it():
    q, gt, vis = random_video(np.random.default_rng(8), F=4, N=5)
    hidden = vis.copy()
    hidden[1:] = False
    q_last = q.copy()
    q_last[:, 0] = 0
    empty = metric(q_last, gt, hidden, gt, hidden)
    assert np.isnan(empty["delta_avg"]) and np.isnan(empty["average_jaccard"])
    assert empty["occlusion_accuracy"] == 1.0  # all evaluated frames correctly predicted hidden
    good = metric(q, gt, vis, gt + [3.0, 0.0], vis)
    mean = mean_over_videos([empty, good])
    assert mean["delta_avg"] == pytest.approx(good["delta_avg"])
    assert mean["occlusion_accuracy"] == pytest.approx(1.0)
    assert mean["num_videos"] == 2 and mean["num_videos_undefined"] == 1


def test_batch_averages_per_video_not_per_point():
    rng = np.random.default_rng(9)
    small = random_video(rng, N=4)
    large = random_video(rng, N=60)
    preds = [(small[1], small[2]), (large[1] + [0.75, 0.0], large[2])]  # perfect / 3 px at 256
    m = tapvid_metrics_batch([small[0], large[0]], [small[1], large[1]], [small[2], large[2]],
                             [p[0] for p in preds], [p[1] for p in preds], frame_size=(64, 64))
    assert m["delta_avg"] == pytest.approx((1.0 + 0.6) / 2)


def test_bad_input_raises():
    q, gt, vis = random_video(np.random.default_rng(10))
    with pytest.raises(ValueError, match="pred_tracks"):
        metric(q, gt, vis, gt[:, :-1], vis)
    with pytest.raises(ValueError, match="gt_visible"):
        metric(q, gt, vis[:-1], gt, vis)
    with pytest.raises(ValueError, match="query_points"):
        metric(q[:, :2], gt, vis, gt, vis)
    with pytest.raises(ValueError, match="query frames"):
        metric(q + [20, 0, 0], gt, vis, gt, vis)
    with pytest.raises(ValueError, match="query_mode"):
        metric(q, gt, vis, gt, vis, mode="last")
    with pytest.raises(ValueError, match="frame_size"):
        metric(q, gt, vis, gt, vis, size=(0, 64))
    with pytest.raises(ValueError, match="bool"):
        metric(q, gt, vis, gt, vis.astype(float) * 0.5)
    bad_gt = gt.copy()
    bad_gt[vis] = np.nan
    with pytest.raises(ValueError, match="finite"):
        metric(q, bad_gt, vis, gt, vis)


def test_nan_predictions_count_as_misses():
    q, gt, vis = random_video(np.random.default_rng(11))
    pred = gt.copy()
    pred[5:] = np.nan
    m = metric(q, gt, vis, pred, vis)
    evaluated = evaluation_mask(q[:, 0].astype(int), vis.shape[0]) & vis
    expected = evaluated[:5].sum() / evaluated.sum()
    assert m["delta_avg"] == pytest.approx(expected)


# ---------------------------------------------------------------------------------------------
# cross-check against the reference formula


def reference_compute_tapvid_metrics(query_points, gt_occluded, gt_tracks, pred_occluded, pred_tracks, query_mode):
    """A compact transcription of google-deepmind/tapnet `evaluation_datasets.compute_tapvid_metrics`.

    Reference layout: query_points (b, n, 3) [t, y, x]; occluded (b, n, t); tracks (b, n, t, 2)
    [x, y], already in 256 x 256 pixels. Returns per-video arrays (b,).
    """
    eye = np.eye(gt_tracks.shape[2], dtype=np.int32)
    if query_mode == "first":
        query_frame_to_eval_frames = np.cumsum(eye, axis=1) - eye
    else:
        query_frame_to_eval_frames = 1 - eye
    query_frame = np.round(query_points[..., 0]).astype(np.int32)
    evaluation_points = query_frame_to_eval_frames[query_frame] > 0
    out = {"occlusion_accuracy": np.sum(np.equal(pred_occluded, gt_occluded) & evaluation_points, axis=(1, 2))
           / np.sum(evaluation_points, axis=(1, 2))}
    visible, pred_visible = ~gt_occluded, ~pred_occluded
    within_all, jaccard_all = [], []
    for thresh in [1, 2, 4, 8, 16]:
        within_dist = np.sum(np.square(pred_tracks - gt_tracks), axis=-1) < np.square(thresh)
        is_correct = within_dist & visible
        frac = np.sum(is_correct & evaluation_points, axis=(1, 2)) / np.sum(visible & evaluation_points, axis=(1, 2))
        out[f"pts_within_{thresh}"] = frac
        within_all.append(frac)
        true_positives = np.sum(is_correct & pred_visible & evaluation_points, axis=(1, 2))
        gt_positives = np.sum(visible & evaluation_points, axis=(1, 2))
        false_positives = ((~visible) & pred_visible) | ((~within_dist) & pred_visible)
        false_positives = np.sum(false_positives & evaluation_points, axis=(1, 2))
        out[f"jaccard_{thresh}"] = true_positives / (gt_positives + false_positives)
        jaccard_all.append(out[f"jaccard_{thresh}"])
    out["average_jaccard"] = np.mean(np.stack(jaccard_all, axis=1), axis=1)
    out["average_pts_within_thresh"] = np.mean(np.stack(within_all, axis=1), axis=1)
    return out


@pytest.mark.parametrize("query_mode", ["first", "strided"])
def test_matches_the_reference_formula_on_random_data(query_mode):
    rng = np.random.default_rng(12)
    W, H, F, N, B = 64, 48, 12, 40, 5  # non-square: the per-axis rescaling matters
    videos = []
    for _ in range(B):
        q, gt, vis = random_video(rng, F=F, N=N, size=(W, H))
        if query_mode == "strided":  # queries at random visible frames
            t = np.array([rng.choice(np.flatnonzero(vis[:, n])) for n in range(N)])
            q = np.c_[t, gt[t, np.arange(N)]]
        pred = gt + rng.normal(0, 1.2, gt.shape) * rng.uniform(0.1, 3.0, (1, N, 1))
        pred_vis = np.where(rng.random(vis.shape) < 0.2, ~vis, vis)
        videos.append((q, gt, vis, pred, pred_vis))

    ours = tapvid_metrics_batch(*[[v[i] for v in videos] for i in range(5)], frame_size=(W, H), query_mode=query_mode)

    to_256 = np.array([256 / W, 256 / H])
    ref_q = np.stack([np.c_[v[0][:, 0], v[0][:, 2] * 256 / H, v[0][:, 1] * 256 / W] for v in videos])  # [t, y, x]
    ref = reference_compute_tapvid_metrics(
        ref_q,
        np.stack([~v[2].T for v in videos]),
        np.stack([v[1].transpose(1, 0, 2) * to_256 for v in videos]),
        np.stack([~v[4].T for v in videos]),
        np.stack([v[3].transpose(1, 0, 2) * to_256 for v in videos]),
        query_mode,
    )
    ref_mean = {k: float(np.mean(v)) for k, v in ref.items()}  # per video, then over videos
    ref_mean["delta_avg"] = ref_mean["average_pts_within_thresh"]
    for key in RATE_KEYS + ["average_pts_within_thresh"]:
        assert ours[key] == pytest.approx(ref_mean[key], rel=1e-12, abs=1e-12), key
    assert 0.2 < ours["delta_avg"] < 0.9  # the random case is not degenerate
