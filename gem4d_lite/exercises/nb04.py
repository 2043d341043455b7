"""Checks for notebook 04 (closed loop): success rates by task, the extracted path's distance to the expert's."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gem4d_lite.exercises import call
from gem4d_lite.world.tasks import TASKS


def reference_rates(success: np.ndarray, tasks: np.ndarray) -> dict[str, float]:
    """Success rate per task and over all ("all") of booleans (S seeds, K generations, N episodes)."""
    success, tasks = np.asarray(success, bool), np.asarray(tasks)
    rates = {task: float(success[:, :, tasks == task].mean()) for task in np.unique(tasks)}
    rates["all"] = float(success.mean())
    return rates


def check_rates(answer: Callable, success: np.ndarray, tasks: np.ndarray, live_rates: dict | None = None) -> str:
    """Exercise 1: ``answer(success, tasks)`` -> {task: rate, "all": rate}; on the live run and on random outcomes."""
    rng = np.random.default_rng(0)
    fake_tasks = np.array([TASKS[i % len(TASKS)] for i in range(12)])
    fake = rng.random((2, 3, 12)) < np.linspace(0.1, 0.9, 12)  # (seeds, generations, episodes), unequal rates
    for name, (s, t) in {"random outcomes": (fake, fake_tasks), "the live run": (np.asarray(success), np.asarray(tasks))}.items():
        yours, truth = call(answer, s, t), reference_rates(s, t)
        assert set(yours) == set(truth), f"{name}: keys {sorted(yours)} instead of {sorted(truth)}"
        bad = {k: (round(float(yours[k]), 4), round(v, 4)) for k, v in truth.items() if abs(float(yours[k]) - v) > 1e-12}
        assert not bad, f"{name}: (yours, right) = {bad}"
    if live_rates is not None:
        assert all(abs(live_rates[k] - v) < 1e-12 for k, v in reference_rates(success, tasks).items())
    return "on the live run: " + ", ".join(f"{k} {v:.0%}" for k, v in reference_rates(success, tasks).items())


def translation_errors(trajectory: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(F,) distance (m) between each frame's extracted EE position and the true one (NaN where there is no pose)."""
    return np.linalg.norm(np.asarray(trajectory, float)[:, :3, 3] - np.asarray(truth, float)[:, :3, 3], axis=1)


def check_median_error(answer: Callable, trajectory: np.ndarray | None, truth: np.ndarray) -> str:
    """Exercise 2: ``answer(trajectory, truth)`` -> the median over frames of the translation error (m), NaNs left out.

    Checked on the live run (when AIDS returned a trajectory) and on a made-up one with known errors and a gap.
    """
    truth = np.asarray(truth, float)
    made_up = truth.copy()
    offsets = np.linspace(0.01, 0.09, len(truth))
    made_up[:, 0, 3] += offsets
    made_up[1, :3, 3] = np.nan  # AIDS had no pose there
    expected = float(np.median(np.delete(offsets, 1)))
    yours = float(call(answer, made_up, truth))
    assert abs(yours - expected) < 1e-9, (f"made-up path with errors {np.round(offsets, 3)} m and no pose at frame 1: "
                                          f"the median is {expected:.4f} m, you get {yours:.4f}")
    if trajectory is None:
        return f"on the made-up path {expected:.3f} m (AIDS returned no trajectory on the live run)"
    errors = translation_errors(trajectory, truth)
    live = float(np.median(errors[np.isfinite(errors)]))
    yours = float(call(answer, trajectory, truth))
    assert abs(yours - live) < 1e-9, f"live run: {yours:.4f} m against {live:.4f} m"
    return f"the extracted path is {100 * live:.1f} cm from the expert's (median over frames); a grasp needs a few mm"
