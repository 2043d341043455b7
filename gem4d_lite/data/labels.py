"""Class labels of clips for the FVD-lite feature extractor: (task, named color), 4 x 4 = 16 classes."""

from __future__ import annotations

import numpy as np

from gem4d_lite.world.assets import PALETTE
from gem4d_lite.world.tasks import TASKS

NUM_CLASSES = len(TASKS) * len(PALETTE)


def clip_labels(tasks: np.ndarray, instructions: np.ndarray) -> np.ndarray:
    """Class of each clip (N,) int64: task index * 4 + index of the first palette color named.

    tasks, instructions: (N,) strings as stored in :class:`gem4d_lite.data.clips.Clips`.
    """
    colors = list(PALETTE)
    labels = []
    for task, text in zip(tasks, instructions):
        named = [w for w in str(text).split() if w in colors]
        if str(task) not in TASKS or not named:
            raise ValueError(f"cannot label clip: task {task!r}, instruction {text!r}")
        labels.append(TASKS.index(str(task)) * len(colors) + colors.index(named[0]))
    return np.array(labels, np.int64)
