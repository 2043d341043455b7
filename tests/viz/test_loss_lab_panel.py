"""The loss lab's figures (viz/loss_lab_panel.py) label their axes."""

import matplotlib
import pytest

from gem4d_lite.eval.loss_lab import make_lab_data
from gem4d_lite.studies import loss_lab_sweep
from gem4d_lite.viz import loss_lab_panel

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def data():
    return make_lab_data(6, seed=3, num_tracks=96), make_lab_data(3, seed=4, num_tracks=96)


def test_figures_label_their_axes(data):
    _, test = data
    fig = loss_lab_panel.tracks_figure(test.frames[:2, 0], test.tracks[:2], test.tracks_a[:2], {"x": test.tracks[:2]},
                                       test.visible[:2])
    assert [ax.get_xlabel() for ax in fig.axes[:3]] == ["u (px)", "u (px)", "true along-stripe displacement, last frame (px)"]
    cache = loss_lab_sweep.load()
    fig = loss_lab_panel.sweep_figure(cache, lambda **kw: loss_lab_sweep.key(kw))
    assert all(ax.get_ylabel() for ax in fig.axes)
