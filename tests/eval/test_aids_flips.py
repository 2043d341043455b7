"""The flips notebook 03 shows are real: the chosen clip succeeds at the widget's defaults and fails at each
chosen change, and kappa* flips only with the floor off (gem4d_lite.eval.aids_flips)."""

import numpy as np
import pytest

from gem4d_lite.aids.faults import inject_fault
from gem4d_lite.eval import aids_flips


@pytest.fixture(scope="module")
def widget_episode():
    return aids_flips.clip_episode(aids_flips.WIDGET_CLIP)


@pytest.fixture(scope="module")
def base(widget_episode):
    return aids_flips.run_setting(widget_episode, aids_flips.WIDGET_BASE, keep_result=True)


def _fake_frame(episode, setting):
    s = {**aids_flips.DEFAULTS, **setting}
    clip = inject_fault(episode.rgb, episode.depth, s["fault"], s["strength"], np.random.default_rng(s["fault_seed"]))
    return int(np.nonzero(clip.source_frame < 0)[0][0])


def test_the_widget_defaults_succeed(widget_episode, base):
    assert base.success and base.status == "ok"
    fake = _fake_frame(widget_episode, aids_flips.WIDGET_BASE)
    assert "floor" in base.result.recovered.reasons[fake]  # the floor caught the fake frame
    assert np.isfinite(base.translation_error).all()  # every frame is scored, the fake one included
    assert base.translation_error[fake] < 0.02


@pytest.mark.parametrize("change", aids_flips.WIDGET_FLIPS, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()))
def test_each_chosen_change_makes_the_clip_fail(widget_episode, change):
    report = aids_flips.run_setting(widget_episode, {**aids_flips.WIDGET_BASE, **change})
    assert not report.success
    assert np.nanmax(report.translation_error) > 0.04  # some frame's pose is centimeters off


def test_without_the_floor_the_fake_pose_is_kept_and_scored(widget_episode, base):
    report = aids_flips.run_setting(widget_episode, {**aids_flips.WIDGET_BASE, "kappa_floor": 0.0}, keep_result=True)
    fake = _fake_frame(widget_episode, aids_flips.WIDGET_BASE)
    assert report.result.recovered.source[fake] == "registration"
    assert report.result.kappa[fake] == pytest.approx(base.result.kappa[fake])  # the same fit, now kept
    assert report.translation_error[fake] > 0.1  # against the pose of the frame it was faked from


def test_kappa_star_never_flips_the_widget_clip(widget_episode, base):
    assert np.nanmax(base.result.kappa) < aids_flips.DEFAULTS["kappa_star"]  # a perfect fit scores ~0.87
    trials = aids_flips.one_at_a_time(widget_episode, aids_flips.WIDGET_BASE, {"kappa_star": [0.0, 0.85]})
    assert [t.knob for t in trials] == ["", "kappa_star", "kappa_star"]
    assert not any(t.flips for t in trials) and aids_flips.flip_ranges(trials) == {}


def test_kappa_star_flips_only_with_the_floor_off():
    episode = aids_flips.clip_episode(aids_flips.KAPPA_STAR_CLIP)
    trials = aids_flips.one_at_a_time(episode, aids_flips.KAPPA_STAR_BASE,
                                      {"kappa_star": [aids_flips.KAPPA_STAR_FLIP["kappa_star"]],
                                       "kappa_floor": [aids_flips.DEFAULTS["kappa_floor"]]})
    assert trials[0].success  # floor off, default kappa*: the jump test catches the fake pose
    assert aids_flips.flip_ranges(trials) == {"kappa_star": [aids_flips.KAPPA_STAR_FLIP["kappa_star"]]}


def test_widget_config_refuses_unknown_knobs():
    assert aids_flips.widget_config({"kappa_floor": 0.2}).pose.kappa_floor == 0.2
    assert not aids_flips.widget_config({"variant": "no fallback"}).pose.fallback
    with pytest.raises(ValueError, match="unknown widget knobs"):
        aids_flips.widget_config({"kapa_floor": 0.2})


def test_search_finds_the_floor_flip_within_its_budget():
    found = aids_flips.search([aids_flips.WIDGET_CLIP], [aids_flips.WIDGET_BASE], {"kappa_floor": [0.0]}, budget_s=60)
    assert len(found) == 1 and found[0]["clip"] == aids_flips.WIDGET_CLIP
    assert [(t.knob, t.value, t.success) for t in found[0]["flips"]] == [("kappa_floor", 0.0, False)]
    assert aids_flips.search([aids_flips.WIDGET_CLIP], [aids_flips.WIDGET_BASE], budget_s=0) == []


@pytest.mark.parametrize("fault_seed", aids_flips.FLOOR_SEEDS)
def test_the_floor_flips_these_collapse_seeds(widget_episode, fault_seed):
    setting = {"fault": "collapse", "fault_seed": fault_seed}
    assert aids_flips.run_setting(widget_episode, setting).success
    assert not aids_flips.run_setting(widget_episode, {**setting, "kappa_floor": 0.0}).success
