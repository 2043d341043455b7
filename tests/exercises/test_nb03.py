"""Notebook 03's checks pass the model answers and reject wrong ones, on notebook 03's clip."""

import numpy as np
import pytest

from gem4d_lite.aids.config import AIDSConfig
from gem4d_lite.exercises import nb03 as checks
from gem4d_lite.solutions import nb03 as solutions
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode


@pytest.fixture(scope="module")
def episode():
    return make_episode("pick_up_block", SEED_START["test"] + 501)


def test_no_drop_test(episode):
    checks.check_no_drop_test(solutions.exercise_1, episode)
    with pytest.raises(AssertionError):
        checks.check_no_drop_test(lambda: {"event_kind": "re-ground", "succeeds": True}, episode)
    with pytest.raises(AssertionError):
        checks.check_no_drop_test(lambda: {"event_kind": "re-anchor", "succeeds": False}, episode)


def test_checked_frames(episode):
    checks.check_checked_frames(solutions.exercise_2, episode)
    ignores_kappa_star = lambda k, floor, star: [t for t in range(1, len(k)) if k[t] >= floor]
    with pytest.raises(AssertionError):  # right at kappa* = 1 and 0.9, not at 0.8
        checks.check_checked_frames(ignores_kappa_star, episode)


@pytest.mark.slow
def test_floor(episode):
    pose_cfg = AIDSConfig().pose
    fakes = checks.collapsed_fakes(episode, range(4))
    checks.check_floor(solutions.exercise_3, episode, fakes, pose_cfg)
    no_floor = lambda f, eps_t, eps_R, star, floor: solutions.exercise_3(f, eps_t, eps_R, star, 0.0)
    accepted_off = [f["seed"] for f in fakes if solutions.exercise_3(f, pose_cfg.eps_t, pose_cfg.eps_R, pose_cfg.kappa_star, 0.0)]
    accepted_on = [f["seed"] for f in fakes if solutions.exercise_3(f, pose_cfg.eps_t, pose_cfg.eps_R, pose_cfg.kappa_star, pose_cfg.kappa_floor)]
    assert accepted_off != accepted_on, "these fault seeds must let the floor matter, or the wrong rule below passes"
    with pytest.raises(AssertionError):
        checks.check_floor(no_floor, episode, fakes, pose_cfg)


def test_each_setting_runs_the_pipeline_once_per_clip(episode):
    first = checks.outcome_of(episode, delta=1.0)
    assert checks.outcome_of(episode, delta=1.0) is first  # remembered: a re-run check cell runs no AIDS
    fresh = checks.extract_with(episode, delta=1.0)
    assert first["config"].gate.delta == 1.0
    for key in ("success", "status", "reanchor_frames", "reground_frames", "checked_frames", "fallback_frames"):
        assert first[key] == fresh[key], key  # the outcome of a fresh run
