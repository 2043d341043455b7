"""Linear probes of m_t (eval/probes.py): the per-token targets are the scene's inverse depth, camera-induced
motion (Eq. 1 with a static scene) and moving fraction; the ridge probe scores a linear readout near 1 and an
unrelated one near or below 0; probe_report splits by clip; mid_features returns one m_t token per video token."""

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import Clips
from gem4d_lite.data.vocabulary import MAX_WORDS, world_vocabulary
from gem4d_lite.eval.probes import PROBE_LABELS, linear_probe, mid_features, probe_report, probe_sentence, probe_targets
from gem4d_lite.models.vae import TinyVAE
from gem4d_lite.models.world_model_config import WorldModelConfig

torch.set_num_threads(1)
K = np.array([[40.0, 0.0, 16.0], [0.0, 40.0, 16.0], [0.0, 0.0, 1.0]])
N, FRAMES, SIZE, PATCH = 6, 3, 32, 16


def _translation(x: float) -> np.ndarray:
    pose = np.eye(4)
    pose[0, 3] = x
    return pose


def test_targets_are_pooled_inverse_depth_camera_motion_and_moving_fraction():
    depth = np.full((FRAMES, SIZE, SIZE), 2.0)
    depth[:, :PATCH, :PATCH] = 1.0  # the top-left token is nearer
    moving = np.zeros((FRAMES, SIZE, SIZE), bool)
    moving[2, :PATCH // 2, PATCH:] = True  # half of the top-right token moves in frame 2
    cam0_T_cam = np.stack([_translation(0.1 * f) for f in range(FRAMES)])  # the camera slides along its x axis
    targets = probe_targets(depth, moving, cam0_T_cam, K, patch=PATCH)
    assert targets.shape == (FRAMES - 1, (SIZE // PATCH) ** 2, 3)
    np.testing.assert_allclose(targets[:, :, 0], [[1.0, 0.5, 0.5, 0.5]] * (FRAMES - 1))
    # a static point at depth z shifts by -f * dx / z pixels when the camera moves dx to the right
    np.testing.assert_allclose(targets[:, :, 1], [[-4.0, -2.0, -2.0, -2.0]] * (FRAMES - 1), atol=1e-9)
    np.testing.assert_allclose(targets[:, :, 2], [[0.0, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0]])


def test_a_still_camera_induces_no_motion():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 3.0, (FRAMES, SIZE, SIZE))
    targets = probe_targets(depth, np.zeros(depth.shape, bool), np.tile(np.eye(4), (FRAMES, 1, 1)), K, patch=PATCH)
    np.testing.assert_allclose(targets[:, :, 1], 0.0, atol=1e-9)


def test_the_ridge_probe_reads_a_linear_target_and_not_noise():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 8))
    y = np.c_[x @ rng.normal(size=8), rng.normal(size=400)]  # a linear readout, and noise
    r2 = linear_probe(x[:200], y[:200], x[200:], y[200:])
    assert r2.shape == (2,)
    assert r2[0] > 0.99
    assert r2[1] < 0.05


@pytest.fixture(scope="module")
def clips(random_clips) -> Clips:
    return random_clips(N, FRAMES, SIZE)


def test_probe_report_fits_on_the_first_clips_and_scores_the_others(clips):
    targets = np.stack([probe_targets(clips.depth[i].astype(np.float64), clips.moving[i], clips.cam0_T_cam[i],
                                      clips.K) for i in range(N)])  # (N, F-1, tokens, 3)
    rng = np.random.default_rng(1)
    mixing = rng.normal(size=(3, 5))
    features = targets @ mixing + 1e-6 * rng.normal(size=targets.shape[:-1] + (5,))  # m_t that holds the targets
    report = probe_report(features, clips)
    assert set(report) == {"inverse_depth", "camera_motion_u", "moving_fraction"}
    # the ridge also shrinks the intercept, so even an exact linear readout scores a little under 1
    assert report["inverse_depth"] > 0.8 and report["moving_fraction"] > 0.8
    # the camera never moves in these clips: the target is constant, nothing to explain (R^2 of a constant)
    assert report["camera_motion_u"] <= 1.0
    noise = probe_report(rng.normal(size=features.shape), clips)
    assert noise["inverse_depth"] < 0.2 and noise["moving_fraction"] < 0.2


def test_mid_features_has_one_token_per_video_token(clips):
    torch.manual_seed(0)
    vae = TinyVAE(latent_channels=4, widths=(8, 8, 8)).eval()
    config = WorldModelConfig(variant="none", hidden=32, depth=3, mid_block=2, vocabulary=world_vocabulary(),
                              instruction_length=MAX_WORDS, num_frames=FRAMES - 1, latent_size=SIZE // 4)
    video = config.build_video()
    features = mid_features(video, vae, config.tokenizer(), clips)
    assert features.shape[:2] == (N, FRAMES - 1) and features.shape[-1] == 32
    assert features.shape[2] * (FRAMES - 1) == video.num_tokens
    again = mid_features(video, vae, config.tokenizer(), clips)
    np.testing.assert_array_equal(features, again)  # seeded noise: the same m_t
    other_time = mid_features(video, vae, config.tokenizer(), clips, t=0.9)
    assert not np.allclose(features, other_time)


def test_probe_sentence_follows_the_numbers():
    reports = {"a": {"inverse_depth": 0.50, "camera_motion_u": 0.40, "moving_fraction": 0.30},
               "b": {"inverse_depth": 0.70, "camera_motion_u": 0.41, "moving_fraction": 0.10}}
    sentence = probe_sentence(reports, "a", "b")
    assert "inverse depth: b 0.70 is higher than a 0.50" in sentence
    assert "camera motion (u): b 0.41 is about the same as a 0.40" in sentence
    assert "moving fraction: b 0.10 is lower than a 0.30" in sentence
    assert set(PROBE_LABELS) == set(reports["a"])
