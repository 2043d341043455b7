"""Closed-loop figures: expert vs extracted EE paths, and the per-model summary table."""

import numpy as np
import pytest

from gem4d_lite.viz.closed_loop_views import trajectory_figure


def _path(offset: float) -> np.ndarray:
    poses = np.repeat(np.eye(4)[None], 5, axis=0)
    poses[:, 0, 3] = np.linspace(0.0, 0.1, 5) + offset
    poses[:, 2, 3] = 0.2
    return poses


def test_trajectory_figure_draws_the_expert_and_every_extracted_path():
    fig = trajectory_figure(_path(0.0), {"none": _path(0.01), "dynamic": None}, title="reach")
    top, height = fig.axes
    assert len(top.lines) == 4  # expert, none, the "no trajectory" legend entry, the start star
    assert len(height.lines) == 2  # expert and none over frames
    assert np.allclose(top.lines[1].get_xdata(), (_path(0.01)[:, 0, 3]) * 100)  # centimeters
    with pytest.raises(ValueError, match="expert must be"):
        trajectory_figure(np.zeros((5, 3)), {})
