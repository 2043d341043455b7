"""Notebook 01's checks pass the model answers and reject wrong ones (and a blank stub is 'not solved yet')."""

import numpy as np
import pytest

from gem4d_lite.exercises import NotSolved, attempt
from gem4d_lite.exercises import nb01 as checks
from gem4d_lite.solutions import nb01 as solutions

K = np.array([[64.0, 0, 32], [0, 64.0, 32], [0, 0, 1]])


def stub(*args):
    raise NotImplementedError


def test_pixel_shifts():
    assert "parallax" in checks.check_pixel_shifts(solutions.exercise_1, K)
    depth_scaled_rotation = lambda k: {**solutions.exercise_1(k), "rotation_near_px": solutions.exercise_1(k)["rotation_far_px"] * 5}
    with pytest.raises(AssertionError):
        checks.check_pixel_shifts(depth_scaled_rotation, K)
    hardcoded = lambda k: solutions.exercise_1(K)  # right for one focal length only
    with pytest.raises(AssertionError):
        checks.check_pixel_shifts(hardcoded, K)


def test_scale():
    checks.check_scale(solutions.exercise_2)
    with pytest.raises(AssertionError):
        checks.check_scale(lambda r: {"scale": r, "block_motion_ratio": 1.0})  # "the block moves as far"
    with pytest.raises(AssertionError):
        checks.check_scale(lambda r: {"scale": 1.0 / r, "block_motion_ratio": 1.0 / r})


def test_hidden_motion():
    checks.check_hidden_motion(solutions.exercise_3)
    with pytest.raises(AssertionError):
        checks.check_hidden_motion(lambda s, a: s * np.sin(np.radians(a)))  # the visible part
    with pytest.raises(AssertionError):
        checks.check_hidden_motion(lambda s, a: 0.05 * np.cos(np.radians(30.0)))  # one case's number


def test_attempt_reports_each_outcome(capsys):
    assert attempt(checks.check_hidden_motion, stub) == "not solved yet"
    assert attempt(checks.check_hidden_motion, lambda s, a: None) == "not solved yet"
    assert attempt(checks.check_hidden_motion, lambda s, a: 0.0) == "wrong"
    assert attempt(checks.check_hidden_motion, solutions.exercise_3) == "solved"
    out = capsys.readouterr().out
    assert "not solved yet" in out and "not right yet" in out and "correct:" in out
    with pytest.raises(NotSolved):
        checks.check_pixel_shifts(stub, K)
