"""The closed loop's ceiling, AIDS on the true video with estimated depth (notebook 04 shows it beside the
rollouts), and the per-frame fallback count."""

import numpy as np
import pytest

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.eval.closed_loop import fallback_frames, true_video_run
from gem4d_lite.viz.closed_loop_views import summary_rows


def biased_depth(episode):
    """A stand-in for the depth estimator (the shipped one is tested in tests/checkpoints): the true depth 1 mm off."""
    return lambda frames: episode.depth + 0.001


def test_the_true_video_runs_on_estimated_depth(episodes_by_task):
    episode = episodes_by_task["reach_target"]
    estimator, calls = biased_depth(episode), []

    def depth_fn(frames):
        calls.append(frames.copy())
        return estimator(frames)

    run = true_video_run(episode, depth_fn)
    assert np.array_equal(run.generated, episode.rgb)  # the true frames...
    assert len(calls) == 1 and np.array_equal(calls[0], episode.rgb)  # ...with their depth estimated
    np.testing.assert_allclose(run.depth, episode.depth + 0.001)  # what AIDS saw
    assert run.report.result.config.depth_source == "estimator"
    assert np.isfinite(run.report.translation_error).all()  # every frame graded against the expert's path
    frames = fallback_frames(run)
    sources = run.report.result.recovered.source
    assert frames == [t for t in range(episode.num_frames) if sources[t] != "registration"]
    table = summary_rows({"true video, estimated depth": run})
    assert "| true video, estimated depth | true frames |" in table


def test_the_ceiling_refuses_true_depth(episodes_by_task):
    with pytest.raises(ValueError, match="estimated depth"):
        episode = episodes_by_task["reach_target"]
        true_video_run(episode, biased_depth(episode), AIDSConfig(depth_source="true"))
