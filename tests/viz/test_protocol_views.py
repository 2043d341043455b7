"""Rollouts with their point tracks: the tracker's output on each row, ground truth beside."""

import numpy as np
import pytest

from gem4d_lite.viz.protocol_views import tracked_rollouts, tracks_figure


def test_tracks_on_the_true_video_follow_the_exact_tracks_and_the_figure_has_a_row_per_model(episodes_by_task):
    episode = episodes_by_task["pick_up_block"]
    still = np.repeat(episode.rgb[:1], episode.num_frames, axis=0)
    tracked = tracked_rollouts({"true frames": episode.rgb, "copy I_0": still}, episode.tracks, episode.visible)
    truth_uv, truth_vis = tracked["truth"]
    assert truth_uv.shape[1] == episode.visible[0].sum()
    uv, vis = tracked["true frames"]
    error = np.linalg.norm(uv - truth_uv, axis=-1)[vis & truth_vis]
    assert np.median(error) < 0.5  # LK on the true frames: sub-pixel on most points
    assert np.allclose(tracked["copy I_0"][0], truth_uv[:1])  # nothing moves in a still clip
    moving = np.zeros(truth_uv.shape[1], bool)
    moving[:5] = True
    fig = tracks_figure(episode.rgb, {"true frames": episode.rgb, "copy I_0": still}, tracked, moving,
                        title=episode.instruction, frames=[0, 4, 8])
    assert len(fig.axes) == 3 * 3
    with pytest.raises(ValueError, match="no tracks"):
        tracks_figure(episode.rgb, {"other": still}, tracked, moving)
    with pytest.raises(ValueError, match="moving must have shape"):
        tracks_figure(episode.rgb, {"copy I_0": still}, tracked, moving[:3])
