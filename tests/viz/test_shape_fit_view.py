"""The estimated-depth grasp figure draws the noisy cloud, the fitted cube and the pipeline's chosen grasp."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from gem4d_lite.aids.config import AIDSConfig  # noqa: E402
from gem4d_lite.aids.pipeline import AIDSResult  # noqa: E402
from gem4d_lite.checkpoints.loaders import depth_function  # noqa: E402
from gem4d_lite.eval.aids_evaluate import run_on_episode  # noqa: E402
from gem4d_lite.viz.shape_fit_view import shape_fit_plot  # noqa: E402
from gem4d_lite.world.episode import make_episode  # noqa: E402


def test_the_figure_shows_cloud_fit_and_grasp():
    episode = make_episode("pick_up_block", 21)
    report = run_on_episode(episode, AIDSConfig(depth_source="estimator"), keep_result=True,
                            depth_fn=depth_function())
    result = report.result
    assert result.grounding.target.shape is not None and result.grasp is not None
    fig = shape_fit_plot(result, true_points=np.zeros((4, 3)))
    top = fig.axes[0]
    labels = [h.get_label() for h in top.get_legend_handles_labels()[0]]
    assert any(label.startswith("fitted block") for label in labels)
    assert any(label.startswith("grasp, jaws") for label in labels)
    assert {"cloud from true depth", "cloud from estimated depth"} <= set(labels)
    lime = [line for line in top.lines if line.get_color() == "lime" and len(line.get_xdata()) == 5]
    assert len(lime) == 6  # the cube's six faces
    grasp = next(line for line in top.lines if line.get_color() == "red")
    contacts = result.grasp_candidates.contacts[result.grasp.index]
    assert np.allclose(grasp.get_xdata(), contacts[:, 0])


def test_a_result_without_a_grounded_cloud_is_refused():
    with pytest.raises(ValueError, match="no grounded target"):
        shape_fit_plot(AIDSResult())
