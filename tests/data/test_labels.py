"""Clip labels of the FVD-lite feature extractor: task x first named color."""

import numpy as np
import pytest

from gem4d_lite.data.labels import NUM_CLASSES, clip_labels


def test_clip_labels_combine_task_and_the_first_named_color():
    labels = clip_labels(np.array(["reach_target", "slide_block_to_target", "put_block_in_bin"]),
                         np.array(["touch the blue target", "push the red block onto the green target",
                                   "drop the yellow block into the bin"]))
    assert labels.tolist() == [0 * 4 + 2, 2 * 4 + 0, 3 * 4 + 3]  # palette order red, green, blue, yellow
    assert NUM_CLASSES == 16
    with pytest.raises(ValueError, match="cannot label"):
        clip_labels(np.array(["reach_target"]), np.array(["touch the target"]))
