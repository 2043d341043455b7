"""The depth comparison figure of notebook 02b: one row per depth source, graded against the truth."""

import numpy as np

from gem4d_lite.viz.depth_views import depth_rows_figure


def test_each_depth_row_is_labelled_with_its_error_against_the_truth():
    rng = np.random.default_rng(0)
    truth = rng.uniform(0.5, 1.5, (5, 8, 8)).astype(np.float32)
    frames = rng.integers(0, 256, (5, 8, 8, 3), dtype=np.uint8)
    rows = {"exact": truth.copy(), "ten percent far": truth * 1.1}
    fig = depth_rows_figure(frames, rows, truth, shown=[0, 2, 4], title="a clip")
    image_axes = [ax for ax in fig.axes if ax.images and ax.get_label() != "<colorbar>"]
    assert len(image_axes) == 4 * 3  # RGB, two sources, the truth; three frames each
    labels = [ax.get_ylabel() for ax in image_axes if ax.get_ylabel()]
    assert labels == ["generated RGB", "exact\nAbsRel 0.000", "ten percent far\nAbsRel 0.100", "true depth"]
