"""Competence grading: floors, tracking scores on hand-made tracks, paired rollouts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import clips_from_episodes, moving_mask
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.eval.competence import clip_psnr, floors, generate_clips, track_parts, tracking_by_part, tracking_scores
from gem4d_lite.metrics.video import psnr
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.world_model_config import WorldModelConfig
from gem4d_lite.tiny_data import sample_path
from gem4d_lite.world.episode import load_episode
from gem4d_lite.world.tasks import TASKS

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def clips():
    return clips_from_episodes([load_episode(sample_path(task)) for task in TASKS])


def test_clip_arrays_follow_the_episodes(clips):
    episode = load_episode(sample_path("pick_up_block"))
    i = list(TASKS).index("pick_up_block")
    assert np.array_equal(clips.rgb[i], episode.rgb)
    np.testing.assert_allclose(clips.cam0_T_cam[i, 0], np.eye(4), atol=1e-6)
    assert np.array_equal(clips.moving[i], moving_mask(episode))
    # the fingers and the lifted block move; the table, the arm's base and the distractors do not
    owners = episode.track_owner
    assert clips.track_moving[i][owners == "link/left_finger_link"].all()
    assert clips.track_moving[i][owners == episode.task_objects["block"]].all()
    for still in ("table", "link/base_link", "green_block"):
        assert not clips.track_moving[i][owners == still].any(), still


def test_copy_first_floor_is_the_psnr_of_frame_zero_repeated(clips):
    values = floors(clips)
    truth = clips.rgb[0].astype(np.float64)
    expected = np.mean([psnr(truth[0], truth[f], data_range=255.0) for f in range(1, len(truth))])
    assert values["copy_first_psnr"][0] == pytest.approx(expected)
    assert clip_psnr(clips.rgb[0], clips.rgb[0]) == np.inf


def test_tracker_on_true_video_beats_zero_motion(clips):
    values = floors(clips)
    assert (values["true_video_tracking"] > values["zero_motion_tracking"]).all()
    assert (values["true_video_tracking_moving"] > values["zero_motion_tracking_moving"]).all()


def test_tracking_scores_on_hand_made_tracks():
    frames, points = 4, 6
    tracks = np.tile(np.array([[10.0, 20.0]]), (frames, points, 1)).astype(np.float32)
    tracks[:, 3:, 0] += np.arange(frames)[:, None] * 1.0  # points 3..5 move 1 px per frame
    visible = np.ones((frames, points), bool)
    moving = np.arange(points) >= 3
    all_points, moving_points = tracking_scores(None, tracks, visible, moving, (64, 64))
    # zero motion: static points are exact in every frame (1.0); moving ones are off by 1, 2, 3 px in
    # frames 1..3 (frame 0, the query frame, is not scored). TAP-Vid's thresholds 1, 2, 4, 8, 16 px are
    # for 256 x 256 frames: 0.25, 0.5, 1, 2, 4 px at 64 x 64, so 2 + 1 + 1 of the 15 (frame, threshold) pairs hit.
    within = np.array([[d < t * 64 / 256 for t in (1, 2, 4, 8, 16)] for d in (1, 2, 3)])
    assert within.sum() == 4
    assert moving_points == pytest.approx(within.mean())
    assert all_points == pytest.approx((1.0 + within.mean()) / 2)
    assert np.isnan(tracking_scores(None, tracks, visible, np.zeros(points, bool), (64, 64))[1])


def test_tracking_by_part_scores_scene_arm_and_object_separately():
    owner = np.array(["table", "red_block", "link/hand", "link/forearm", "red_block", "cup"])
    moving = np.array([False, False, True, True, True, False])
    parts = track_parts(owner, moving)
    assert parts.tolist() == ["scene", "scene", "arm", "arm", "object", "scene"]
    frames = 4
    tracks = np.tile(np.array([[10.0, 20.0]]), (frames, len(owner), 1)).astype(np.float32)
    tracks[:, 2:4, 0] += np.arange(frames)[:, None] * 1.0  # the arm: 1 px per frame
    tracks[:, 4, 1] += np.arange(frames) * 8.0  # the object: 8 px per frame, beyond every threshold
    scores = tracking_by_part(None, tracks, np.ones(tracks.shape[:2], bool), parts, (64, 64))
    assert scores["scene"] == 1.0
    assert scores["arm"] == pytest.approx(4 / 15)  # as in test_tracking_scores_on_hand_made_tracks
    assert scores["object"] == 0.0
    no_object = tracking_by_part(None, tracks[:, :4], np.ones((frames, 4), bool), parts[:4], (64, 64))
    assert np.isnan(no_object["object"])
    with pytest.raises(ValueError, match="must both be"):
        track_parts(owner, moving[:3])


def test_generated_clips_keep_the_true_first_frame_and_pair_noise_across_batches(clips):
    torch.manual_seed(0)
    vae = TinyVAE().eval()
    config = WorldModelConfig(hidden=32, depth=2, heads=4, vocabulary=world_vocabulary())
    video = config.build_video()
    with torch.no_grad():
        for p in video.parameters():
            p.add_(0.02 * torch.randn_like(p))
    tokenizer = config.tokenizer()
    together = generate_clips(video, vae, tokenizer, clips, steps=2, batch=4)
    one_by_one = generate_clips(video, vae, tokenizer, clips, steps=2, batch=1)
    assert together.shape == clips.rgb.shape and together.dtype == np.uint8
    assert np.array_equal(together[:, 0], clips.rgb[:, 0])
    assert np.abs(together.astype(int) - one_by_one.astype(int)).max() <= 1  # same noise per clip
    other_seed = generate_clips(video, vae, tokenizer, clips, noise_seed=100, steps=2, batch=4)
    assert not np.array_equal(other_seed, together)
    # temperature 0: every seed starts from the origin, the same rollout; 1 is the plain sampler
    cold = [generate_clips(video, vae, tokenizer, clips, noise_seed=s, steps=2, batch=4, noise_scale=0.0)
            for s in (0, 100)]
    assert np.array_equal(cold[0], cold[1]) and not np.array_equal(cold[0], together)
    assert np.array_equal(generate_clips(video, vae, tokenizer, clips, steps=2, batch=4, noise_scale=1.0), together)
    with pytest.raises(ValueError, match="noise_scale"):
        generate_clips(video, vae, tokenizer, clips, steps=2, noise_scale=-1.0)


def test_static_twin_has_an_empty_motion_mask():
    from gem4d_lite.world.episode import make_episode

    twin = make_episode("pick_up_block", 5, freeze_scene=True)
    assert not moving_mask(twin).any()
    assert np.ptp(twin.joints, axis=0).max() == 0 and twin.meta["frozen_scene"]
    moving = make_episode("pick_up_block", 5)
    assert moving_mask(moving).any()
    np.testing.assert_array_equal(twin.rgb[0], moving.rgb[0])  # same scene, textures and camera at frame 0
    np.testing.assert_allclose(twin.world_T_cam, moving.world_T_cam)
