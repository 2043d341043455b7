"""Notebook 04's checks pass the model answers and reject wrong ones (including an all-zero answer)."""

import numpy as np
import pytest

from gem4d_lite.exercises import nb04 as checks
from gem4d_lite.solutions import nb04 as solutions
from gem4d_lite.world.tasks import TASKS

TASK_LIST = np.array(list(TASKS) * 2)
ALL_FAILED = np.zeros((1, 1, len(TASK_LIST)), bool)  # what the live run of notebook 04 gives today


def test_rates():
    checks.check_rates(solutions.exercise_1, ALL_FAILED, TASK_LIST)
    zeros = lambda s, t: {k: 0.0 for k in [*np.unique(t), "all"]}
    with pytest.raises(AssertionError):
        checks.check_rates(zeros, ALL_FAILED, TASK_LIST)  # passes the live run, not the random outcomes
    over_seeds_only = lambda s, t: {**solutions.exercise_1(s, t), "all": float(s[:, 0].mean())}
    with pytest.raises(AssertionError):
        checks.check_rates(over_seeds_only, ALL_FAILED, TASK_LIST)


def test_median_error():
    truth = np.tile(np.eye(4), (9, 1, 1))
    truth[:, :3, 3] = np.random.default_rng(0).normal(size=(9, 3))
    checks.check_median_error(solutions.exercise_2, None, truth)
    live = truth.copy()
    live[:, 2, 3] += 0.02
    checks.check_median_error(solutions.exercise_2, live, truth)
    with pytest.raises(AssertionError):
        checks.check_median_error(lambda tr, t: float(np.nanmean(np.linalg.norm(tr[:, :3, 3] - t[:, :3, 3], axis=1))), live, truth)
    with pytest.raises(AssertionError):  # NaN frames not left out
        checks.check_median_error(lambda tr, t: float(np.median(np.linalg.norm(tr[:, :3, 3] - t[:, :3, 3], axis=1))), live, truth)
