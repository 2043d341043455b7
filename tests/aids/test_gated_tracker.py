"""The dual-criterion gate (aids/gated_tracker.py, paper section 3.3) on real clips built from an episode.

Every decision is checked against the signals the track stores: re-ground where ds_t < -delta (or the previous
frame's EE mask is empty), else re-anchor where s_t < tau, else propagate; with the gate off, nothing is ever
re-anchored or re-grounded and the first anchors are tracked to the end. Each branch is made to fire on purpose:
a high tau on a clean clip (the gripper outruns LK, so s_t sinks), a collapsed frame (its keypoints vanish at once),
and an occluder over the EE (its mask comes back empty).
"""

from __future__ import annotations

import numpy as np
import pytest

from gem4d_lite.aids.config import GateConfig, SegmentationConfig, TrackerConfig
from gem4d_lite.aids.faults import inject_fault
from gem4d_lite.aids.gated_tracker import sample_keypoints, track_ee
from gem4d_lite.aids.segmentation import ee_mask
from gem4d_lite.world.dataset import SEED_START
from gem4d_lite.world.episode import make_episode

NO_REGROUND = 1.0  # ds_t >= -1 always: delta = 1 never re-grounds on a drop
NO_REANCHOR = 0.0  # s_t >= 0 always: tau = 0 never re-anchors


@pytest.fixture(scope="module")
def episode():
    """A held-out pick, as in notebook 03 and tests/viz/test_aids_views.py."""
    return make_episode("pick_up_block", SEED_START["test"] + 501)


def _clip(episode, fault: str = "none", seed: int = 0):
    ee = episode.instance == episode.instance_names.index("gripper")
    return inject_fault(episode.rgb, episode.depth, fault, 1.0, np.random.default_rng(seed), ee)


def _track(frames: np.ndarray, gate: GateConfig):
    return track_ee(frames, ee_mask(frames[0]), gate, TrackerConfig(), SegmentationConfig(), np.random.default_rng(0))


def _expected_decisions(track, gate: GateConfig) -> dict[int, str]:
    """The gate's rule applied to the stored signals: frame -> "re-ground" | "re-anchor" (propagated frames absent)."""
    out = {}
    for t in range(1, len(track.masks)):
        lost_before = not track.masks[t - 1].any()
        if gate.enabled and (track.drop[t] < -gate.delta or lost_before):
            out[t] = "re-ground"
        elif gate.enabled and track.retention[t] < gate.tau:
            out[t] = "re-anchor"
    return out


def _decisions(track) -> dict[int, str]:
    return {e.frame: e.kind for e in track.events if e.kind != "lost"}


@pytest.mark.parametrize("fault", ["none", "collapse", "occlusion"])
@pytest.mark.parametrize("gate", [GateConfig(), GateConfig(tau=0.95, delta=NO_REGROUND),
                                  GateConfig(tau=NO_REANCHOR), GateConfig(tau=NO_REANCHOR, delta=NO_REGROUND),
                                  GateConfig(enabled=False)], ids=["default", "tau", "delta", "neither", "off"])
def test_every_decision_follows_the_rule(episode, fault, gate):
    track = _track(_clip(episode, fault).rgb, gate)
    assert _decisions(track) == _expected_decisions(track, gate)
    assert track.retention[0] == 1.0 and track.drop[0] == 0.0
    assert ((track.retention >= 0) & (track.retention <= 1)).all()
    for event in track.events:  # an event carries the signals as stored, before the gate acted on them
        assert (event.retention, event.drop) == (track.retention[event.frame], track.drop[event.frame])
    lost = [t for t in range(len(track.masks)) if not track.masks[t].any()]
    assert lost == [e.frame for e in track.events if e.kind == "lost"]


def test_re_anchor_when_the_retention_falls_below_tau(episode):
    frames = _clip(episode).rgb
    gate = GateConfig(tau=0.95, delta=NO_REGROUND)
    track = _track(frames, gate)
    decisions = _decisions(track)
    anchored = [t for t, kind in decisions.items() if kind == "re-anchor"]
    assert anchored, "the gripper outruns LK within the clip: s_t must drop below 0.95 somewhere"
    assert set(decisions.values()) == {"re-anchor"}
    assert all(track.retention[t] < gate.tau for t in anchored)
    propagated = [t for t in range(1, len(track.masks)) if t not in decisions]
    assert all(track.retention[t] >= gate.tau for t in propagated)
    for event in track.events:  # fresh keypoints come from the most recent non-empty mask, the previous frame's
        if event.kind == "re-anchor":
            assert event.detail == f"from frame {event.frame - 1}"
    # the drop after a re-anchor is measured against the fresh anchors, not against s_{t-1}
    after = [t + 1 for t in anchored if t + 1 < len(track.masks)]
    assert any(track.drop[t] != track.retention[t] - track.retention[t - 1] for t in after)
    # without re-anchoring the first anchors die out; re-anchored ones keep V_t populated
    never = _track(frames, GateConfig(tau=NO_REANCHOR, delta=NO_REGROUND))
    assert _decisions(never) == {}
    assert track.retention[1:].mean() > 2 * never.retention[1:].mean()


def test_re_ground_when_the_retention_collapses(episode):
    clip = _clip(episode, "collapse")
    fake = int(np.nonzero(clip.source_frame < 0)[0][0])
    gate = GateConfig(tau=NO_REANCHOR)
    track = _track(clip.rgb, gate)
    decisions = _decisions(track)
    reground = [t for t, kind in decisions.items() if kind == "re-ground"]
    assert fake in reground and set(decisions.values()) == {"re-ground"}
    assert all(track.drop[t] < -gate.delta for t in reground)
    for t in reground:  # re-grounding segments the EE anew in that frame (the vision-language model's stand-in)
        np.testing.assert_array_equal(track.masks[t], ee_mask(clip.rgb[t]))
        event = next(e for e in track.events if e.frame == t and e.kind == "re-ground")
        assert event.detail == f"{int(track.masks[t].sum())} mask pixels"
    # with the drop test off, the collapsed frame is propagated from the few surviving keypoints: the EE is lost
    lenient = _track(clip.rgb, GateConfig(tau=NO_REANCHOR, delta=NO_REGROUND))
    assert track.masks[fake].any() and not lenient.masks[fake].any()


def test_re_ground_after_a_frame_that_lost_the_ee(episode):
    """An occluder over the EE empties its mask; with nothing left to re-anchor from, the next frame re-grounds."""
    clip = _clip(episode, "occlusion")
    gate = GateConfig(tau=NO_REANCHOR, delta=NO_REGROUND)  # neither signal test can fire: only the lost mask
    track = _track(clip.rgb, gate)
    lost = [e.frame for e in track.events if e.kind == "lost"]
    assert lost, "the occluder must empty the EE mask of some frame"
    decisions = _decisions(track)
    followed = [t + 1 for t in lost if t + 1 < len(track.masks)]
    assert followed and all(decisions.get(t) == "re-ground" for t in followed)
    assert set(decisions) == set(followed)
    for t in followed:
        detail = next(e.detail for e in track.events if e.frame == t and e.kind == "re-ground")
        assert detail.startswith("EE lost in the previous frame") and track.drop[t] >= -gate.delta
        assert track.masks[t].any()  # the EE is found again


def test_the_gate_switched_off_never_intervenes(episode):
    clip = _clip(episode, "collapse")
    on = _track(clip.rgb, GateConfig())
    off = _track(clip.rgb, GateConfig(enabled=False))
    assert {e.kind for e in off.events} == {"lost"}
    # the first anchors are tracked to the end: V_t only shrinks, and ds_t is s_t - s_{t-1}
    assert np.all(np.diff(off.retention) <= 0)
    np.testing.assert_allclose(off.drop[1:], np.diff(off.retention))
    counts = [len(k) for k in off.keypoints]
    assert counts == sorted(counts, reverse=True) and counts[0] == len(on.keypoints[0])
    # the same signals as a gate whose thresholds never fire, up to the first frame it re-grounds for a lost mask
    idle = _track(clip.rgb, GateConfig(tau=NO_REANCHOR, delta=NO_REGROUND))
    first = min(e.frame for e in idle.events if e.kind == "re-ground")
    np.testing.assert_array_equal(off.retention[:first], idle.retention[:first])
    np.testing.assert_array_equal(off.masks[:first], idle.masks[:first])
    # once the EE is lost it stays lost without the gate; the gate finds it again
    lost = min(e.frame for e in off.events if e.kind == "lost")
    assert not off.masks[lost:].any()
    assert on.masks[lost + 1:].any(axis=(1, 2)).all()


def test_the_track_is_reproducible_and_keypoints_lie_in_their_masks(episode):
    frames = _clip(episode).rgb
    a, b = _track(frames, GateConfig()), _track(frames, GateConfig())
    np.testing.assert_array_equal(a.masks, b.masks)
    np.testing.assert_array_equal(a.retention, b.retention)
    assert [e.__dict__ for e in a.events] == [e.__dict__ for e in b.events]
    first = a.keypoints[0].astype(int)
    assert len(first) == min(GateConfig().max_keypoints, int(a.masks[0].sum()))
    assert a.masks[0][first[:, 1], first[:, 0]].all()


def test_sample_keypoints_draws_distinct_mask_pixels():
    mask = np.zeros((8, 8), bool)
    mask[2:4, 3:6] = True
    rng = np.random.default_rng(0)
    points = sample_keypoints(mask, 4, rng)
    assert points.shape == (4, 2) and mask[points[:, 1].astype(int), points[:, 0].astype(int)].all()
    assert len({tuple(p) for p in points}) == 4
    assert sample_keypoints(mask, 100, rng).shape == (6, 2)  # at most the mask's pixels
    assert sample_keypoints(np.zeros((8, 8), bool), 4, rng).shape == (0, 2)
