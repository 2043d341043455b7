"""The evaluation protocol: paired noise, graders on known inputs, the paired bootstrap."""

import dataclasses

import numpy as np
import pytest
import torch

from gem4d_lite.data.clips import clips_from_episodes
from gem4d_lite.eval.competence import tracking_scores
from gem4d_lite.eval.protocol import (CLIP_METRICS, Graders, ProtocolConfig, Row, bootstrap_differences, clip_chamfer,
                                      grade_clips, noise_seeds, paired_difference, reference_rows, video_features)
from gem4d_lite.models.depth_estimator import DepthEstimator
from gem4d_lite.models.video_encoder import VideoEncoder

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def clips(episodes_by_task):
    return clips_from_episodes(list(episodes_by_task.values()))


@pytest.fixture(scope="module")
def graders():
    torch.manual_seed(0)
    return Graders(DepthEstimator((8, 16)).eval(), VideoEncoder(widths=(8, 8, 8), hidden=16, feature_dim=4).eval())


def _row(values: np.ndarray, name: str = "row") -> Row:
    per_clip = {m: values.astype(float) for m in CLIP_METRICS}
    return Row(name, per_clip, values.mean(-1).astype(float), list(range(values.shape[0])), {"kind": "model"})


def test_noise_depends_on_the_episode_and_generation_only(clips):
    clips = dataclasses.replace(clips, seeds=np.array([2_000_000, 2_000_001, 2_000_002, 2_000_003]))
    config = ProtocolConfig(episodes=4)
    assert noise_seeds(clips, 0, config) == noise_seeds(clips, 0, ProtocolConfig(episodes=4, k=9, steps=3))
    assert len(set(noise_seeds(clips, 0, config)) | set(noise_seeds(clips, 1, config))) == 2 * len(clips)
    assert noise_seeds(clips.subset(slice(1, 3)), 2, config) == noise_seeds(clips, 2, config)[1:3]


def test_bad_protocol_settings_are_refused():
    with pytest.raises(ValueError, match="k must be"):
        ProtocolConfig(k=0)
    with pytest.raises(ValueError, match="at least 2"):
        ProtocolConfig(episodes=1)
    with pytest.raises(ValueError, match="guidance must be a finite number"):
        ProtocolConfig(guidance=float("nan"))


def test_guided_grading_is_refused_before_any_work_for_models_trained_without_dropout(tmp_path):
    from dataclasses import asdict

    from gem4d_lite.checkpoints.io import save_checkpoint
    from gem4d_lite.data.vocabulary import world_vocabulary
    from gem4d_lite.eval.protocol import guidance_words, require_guidable
    from gem4d_lite.models.world_model_config import WorldModelConfig

    for name, dropout in (("plain", 0.0), ("dropped", 0.1)):
        config = WorldModelConfig(variant="none", vocabulary=world_vocabulary(), instruction_dropout=dropout)
        save_checkpoint(tmp_path / name, {"w": torch.zeros(1)}, "world_model", asdict(config), {})
    require_guidable([tmp_path / "plain"], 1.0)  # unguided: any model
    require_guidable([tmp_path / "dropped"], 2.0)
    with pytest.raises(ValueError, match="w = 2 needs .* instruction dropout; plain was trained without"):
        require_guidable([tmp_path / "dropped", tmp_path / "plain"], 2.0)
    assert guidance_words(1.0) == "" and guidance_words(2.0) == ", classifier-free guidance w = 2"


def test_ground_truth_grades_are_each_graders_ceiling(clips, graders):
    grades = grade_clips(clips.rgb, clips, graders)
    assert np.isinf(grades["psnr"]).all()  # generated == true frames
    assert np.allclose(grades["ssim"], 1.0)
    for i in range(len(clips)):
        expected = tracking_scores(clips.rgb[i], clips.tracks[i], clips.visible[i], clips.track_moving[i], (64, 64))
        assert grades["tracking"][i] == pytest.approx(expected[0])
    assert np.isfinite(grades["depth_abs_rel"]).all() and np.isfinite(grades["chamfer_l1"]).all()
    assert grades["features"].shape == (len(clips), 4)
    depth = clips.depth[0, 1:].astype(np.float32)
    assert clip_chamfer(depth, depth, clips.K) == 0.0
    assert clip_chamfer(depth * 1.1, depth, clips.K) > 0.005  # 10 % farther: millimeters to centimeters off


def test_reference_rows_floor_and_ceiling(clips, graders):
    reference = video_features(graders.video_encoder, clips.rgb)
    truth, copy, zero = reference_rows(clips, graders, reference)
    assert truth.summary("fvd_lite")[0] == pytest.approx(0.0, abs=1e-6)  # the same clips as the reference
    assert copy.summary("fvd_lite")[0] > 0.0
    assert np.isnan(zero.summary("psnr")[0]) and np.isfinite(zero.summary("tracking")[0])
    assert truth.summary("tracking")[0] > zero.summary("tracking")[0]  # the tracker beats standing still


def test_row_summary_is_mean_and_spread_over_runs():
    values = np.array([[[1.0, 3.0]], [[3.0, 5.0]]])  # 2 seeds x 1 generation x 2 episodes
    mean, std = _row(values).summary("psnr")
    assert mean == 3.0 and std == pytest.approx(np.std([2.0, 4.0], ddof=1))
    assert _row(values[:1]).summary("psnr") == (2.0, 0.0)


def test_paired_difference_of_a_constant_shift_is_exact_and_significant():
    rng = np.random.default_rng(0)
    b = rng.normal(0.5, 0.1, 16) + rng.normal(0.0, 0.002, (3, 2, 16))  # episodes vary much more than seeds
    a = b + 0.02
    higher = paired_difference(_row(a), _row(b), "tracking", resamples=300)
    assert higher["difference"] == pytest.approx(0.02)
    assert higher["significant_better"] and not higher["significant_worse"]
    assert higher["fraction_of_episodes_better"] == 1.0
    lower = paired_difference(_row(a), _row(b), "chamfer_l1", resamples=300)  # lower is better: a is worse
    assert lower["significant_worse"] and lower["fraction_of_episodes_better"] == 0.0


def test_paired_difference_of_noise_is_not_significant():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.5, 0.1, (3, 2, 32)), rng.normal(0.5, 0.1, (3, 2, 32))
    result = paired_difference(_row(a), _row(b), "psnr", resamples=500)
    low, high = result["ci95"]
    assert low < 0.0 < high and not result["significant_better"] and not result["significant_worse"]


def test_fvd_lite_of_single_sets_has_no_interval():
    a, b = _row(np.full((1, 1, 4), 0.5)), _row(np.full((1, 1, 4), 0.4))
    result = paired_difference(a, b, "fvd_lite", resamples=50)
    assert result["difference"] == pytest.approx(0.1)
    assert np.isnan(result["ci95"]).all() and not result["significant_better"] and not result["significant_worse"]


def _loop_bootstrap(xa, xb, resamples, rng):
    """The bootstrap written one resample at a time: what the vectorized one must reproduce."""
    n, diffs = xa.shape[-1], []
    for _ in range(resamples):
        episodes = rng.integers(0, n, n)
        sa, sb = rng.integers(0, xa.shape[0], xa.shape[0]), rng.integers(0, xb.shape[0], xb.shape[0])
        diffs.append(np.nanmean(xa[sa][:, :, episodes]) - np.nanmean(xb[sb][:, :, episodes]))
    return diffs


def test_the_vectorized_bootstrap_draws_the_same_resamples_as_the_loop():
    rng = np.random.default_rng(4)
    xa, xb = rng.normal(size=(3, 2, 17)), rng.normal(size=(1, 2, 17))
    xa[0, 1, 5] = xb[0, 0, 3] = np.nan  # a missing grade is skipped, as nanmean does
    ours = bootstrap_differences(xa, xb, 600, np.random.default_rng(9))  # 600: more than one chunk of resamples
    np.testing.assert_allclose(ours, _loop_bootstrap(xa, xb, 600, np.random.default_rng(9)), rtol=0, atol=1e-12)
    success = rng.random((2, 1, 9)) < 0.5  # Table 2's per-episode successes are booleans
    np.testing.assert_allclose(bootstrap_differences(success, success[::-1], 50, np.random.default_rng(1)),
                               _loop_bootstrap(success, success[::-1], 50, np.random.default_rng(1)), atol=1e-12)
    assert bootstrap_differences(xa, xb, 0, rng) == []
