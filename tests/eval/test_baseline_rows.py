"""The baselines in the tables: a world model that generates depth (``tesseract``) is given the true
first-frame depth, and its own depth can replace the estimator's in Table 1's depth columns and as
AIDS's depth in Table 2, on the same rollouts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gem4d_lite.checkpoints.io import save_checkpoint
from gem4d_lite.checkpoints.loaders import depth_function, load_depth_estimator, load_vae, load_video_encoder
from gem4d_lite.data.clips import clips_from_episodes
from gem4d_lite.data.vocabulary import world_vocabulary
from gem4d_lite.eval.closed_loop import closed_loop, closed_loop_runs
from gem4d_lite.eval.competence import generate_clips, generate_clips_4d
from gem4d_lite.eval.protocol import OWN_DEPTH_SUFFIX, Graders, ProtocolConfig, grade_clips, model_rows
from gem4d_lite.models.world_model_config import WorldModelConfig

torch.set_num_threads(1)


def _world_model(variant: str, num_frames: int, seed: int = 0):
    """An untrained world model at the shipped latent size, its last layer perturbed so that it moves."""
    config = WorldModelConfig(variant=variant, vocabulary=world_vocabulary(), hidden=32, depth=2, heads=4, patch=4,
                              latent_size=16, num_frames=num_frames, mid_block=1, geo_hidden=32, geo_depth=1)
    video = config.build_video()
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in video.final_layer.parameters():
            p.add_(torch.randn(p.shape, generator=generator) * 0.02)
    return video, config


@pytest.fixture(scope="module")
def clips(episodes_by_task):
    return clips_from_episodes([episodes_by_task["pick_up_block"], episodes_by_task["reach_target"]])


def test_a_depth_model_is_given_the_true_first_depth_and_returns_its_own(clips):
    vae = load_vae()
    video, config = _world_model("tesseract", clips.rgb.shape[1] - 1)
    frames, depth = generate_clips_4d(video, vae, config.tokenizer(), clips, steps=2)
    assert frames.shape == clips.rgb.shape and depth.shape == clips.depth.shape
    assert np.array_equal(depth[:, 0], clips.depth[:, 0].astype(np.float32))  # frame 0: the given truth
    assert np.isfinite(depth).all() and (depth > 0).all()
    assert np.array_equal(generate_clips(video, vae, config.tokenizer(), clips, steps=2), frames)
    plain, plain_config = _world_model("none", clips.rgb.shape[1] - 1)
    assert generate_clips_4d(plain, vae, plain_config.tokenizer(), clips, steps=2)[1] is None


def test_own_depth_replaces_the_estimator_in_the_depth_grades(clips):
    graders = Graders(load_depth_estimator(), load_video_encoder())
    true = clips.depth.astype(np.float32)
    exact = grade_clips(clips.rgb, clips, graders, depth=true)
    assert np.allclose(exact["depth_abs_rel"], 0) and np.allclose(exact["depth_delta_1"], 1)
    assert np.allclose(exact["chamfer_l1"], 0)
    estimated = grade_clips(clips.rgb, clips, graders)
    assert (estimated["depth_abs_rel"] > 0).all()  # the estimator is not exact
    for metric in ("psnr", "ssim", "tracking"):  # the frames' grades do not depend on where depth came from
        assert np.array_equal(exact[metric], estimated[metric])


def test_table1_gives_a_depth_model_a_second_row_of_the_same_rollouts(clips, tmp_path):
    vae = load_vae()
    graders = Graders(load_depth_estimator(), load_video_encoder())
    video, config = _world_model("tesseract", clips.rgb.shape[1] - 1)
    stem = tmp_path / "world_tesseract_s0"
    save_checkpoint(stem, video.state_dict(), "world_model", config.as_dict(), {"loop": {"seed": 0}})
    protocol = ProtocolConfig(episodes=2, k=1, steps=2, reference_clips=2, bootstrap=10, guidance=1.0)  # no dropout
    rows = model_rows("tesseract", [stem], vae, clips, graders, np.random.default_rng(0).normal(size=(4, 16)),
                      protocol, progress=False)
    assert [r.name for r in rows] == ["tesseract", "tesseract" + OWN_DEPTH_SUFFIX]
    estimated, own = rows
    assert own.info["depth_source"] == "generated"
    assert np.array_equal(estimated.per_clip["psnr"], own.per_clip["psnr"])  # the same rollouts
    assert not np.array_equal(estimated.per_clip["depth_abs_rel"], own.per_clip["depth_abs_rel"])


def test_aids_reads_the_estimated_or_the_generated_depth_of_one_rollout(episodes_by_task):
    episode = episodes_by_task["reach_target"]
    vae = load_vae()
    video, config = _world_model("tesseract", episode.num_frames - 1)
    estimator, calls = depth_function(), []

    def depth_fn(frames):
        calls.append(frames.copy())
        return estimator(frames)

    runs = closed_loop_runs(episode, video, vae, config.tokenizer(), depth_fn, noise_seed=2, steps=2,
                            depth_sources=("estimator", "generated"))
    assert len(calls) == 1  # only the estimator's run asks the estimator
    assert np.array_equal(runs["estimator"].generated, runs["generated"].generated)  # one rollout
    assert np.array_equal(runs["estimator"].depth, estimator(calls[0]))
    own = runs["generated"].depth
    assert own.shape == episode.depth.shape and np.array_equal(own[0], episode.depth[0].astype(np.float32))
    assert not np.allclose(own, runs["estimator"].depth)
    single = closed_loop(episode, video, vae, config.tokenizer(), depth_fn, noise_seed=2, steps=2,
                         depth_source="generated")
    assert np.array_equal(single.depth, own) and single.report.success == runs["generated"].report.success
    plain, plain_config = _world_model("none", episode.num_frames - 1)
    with pytest.raises(ValueError, match="generates depth"):
        closed_loop(episode, plain, vae, plain_config.tokenizer(), depth_fn, depth_source="generated")
    with pytest.raises(ValueError, match="depth sources"):
        closed_loop_runs(episode, video, vae, config.tokenizer(), depth_fn, depth_sources=("true",))
